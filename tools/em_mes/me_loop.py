"""The Model Exchange loop of the fmpy master: the plant and the controller as FMI 2.0 Model
Exchange FMUs (fmpy's FMU2Model) or as FMI 3.0 ones (FMU3Model, `em-mes run --fmi 3 --interface
me`: the same loop, each call its FMI 3.0 counterpart, `MeFmu`), their continuous states (the plant's x, v, i and the
controller's cost_integral) integrated together by scipy's DOP853, stepped one step at a time,
the controller's cycle end a time event. The FMI calls at each evaluation and at each event are
the Rust masters' (cosim::MeLoop, cosim/src/me.rs, which says why each is where it is); the
integrator is scipy's, so the steps differ, and an event is located on scipy's 7th-order dense
output where the Rust loop integrates again.

Per right-hand-side evaluation at (t, x) in Continuous-Time Mode:

    plant.setTime(t); controller.setTime(t)
    plant.setContinuousStates(x, v, i); controller.setContinuousStates(cost_integral)
    plant.getReal(x, v, acc, i) -> controller.setReal(...); controller.getReal(u) -> plant.setReal(u)
    plant.getDerivatives; controller.getDerivatives

After every accepted step, before it is committed: the plant's event indicator (a change of
domain is a state event, located by bisection on the step's dense output, the inputs set
there), then the trace samples due, and fmi2CompletedIntegratorStep on both (enterEventMode: a
step event; at the cycle end it is the time event's). The solver integrates at most to the
earliest announced nextEventTime, re-read after every event. At the controller's announced
time: fmi2EnterEventMode on both, the new `cycle` to both, and the event iteration
(fmi2NewDiscreteStates on both, outputs passed on where they changed) until neither needs
another round; then Continuous-Time Mode and the states read back.

FMI 3.0 names the calls fmi3SetTime, fmi3SetContinuousStates, fmi3GetContinuousStateDerivatives,
fmi3GetEventIndicators, fmi3EnterEventMode, fmi3UpdateDiscreteStates (fmi2NewDiscreteStates,
its out-arguments for fmi2EventInfo's fields), fmi3EnterContinuousTimeMode and
fmi3CompletedIntegratorStep; nothing else in the loop differs, so the two runs are the same
numbers where the FMUs compute the same ones (tests/test_fmi3.py).

fmpy's own simulate_fmu (CVode) is not used: it sets every input, the discrete `cycle`
included, in Continuous-Time Mode, which FMI 2.0 forbids and the plant refuses. An
evaluation the FMU refuses (fmi2Discard: the air gap closed) ends the run with the FMU's
reason: scipy's DOP853 cannot be asked to retry with a shorter step.
"""

from __future__ import annotations

import ctypes
import math
from types import SimpleNamespace
from typing import Iterable, Mapping

import numpy as np
from fmpy.fmi2 import fmi2EventInfo
from scipy.integrate import DOP853, DenseOutput

from .fmu import STATUS, Fmu, FmuCallError
from .loop import CYCLE, CYCLE_TIME, MEASURED, U, Recorder

#: The solver's defaults: the monolithic reference's tolerances and largest step.
RTOL, ATOL, MAX_STEP = 1e-11, 1e-14, 1e-3
#: At most this many rounds of fmi2NewDiscreteStates per event, and events per cycle.
MAX_EVENT_ITERATIONS, MAX_EVENTS_PER_CYCLE = 20, 10_000
PLANT_STATES, CONTROLLER_STATES = 3, 1


class _EventInfo3:
    """fmi3UpdateDiscreteStates's out-arguments under fmi2EventInfo's names (what the loop reads)."""

    def __init__(self):
        self.flags = [ctypes.c_bool() for _ in range(5)]
        self.next_time = ctypes.c_double()
        self.args = (*map(ctypes.byref, self.flags), ctypes.byref(self.next_time))

    newDiscreteStatesNeeded = property(lambda self: self.flags[0].value)
    terminateSimulation = property(lambda self: self.flags[1].value)
    nominalsOfContinuousStatesChanged = property(lambda self: self.flags[2].value)
    valuesOfContinuousStatesChanged = property(lambda self: self.flags[3].value)
    nextEventTimeDefined = property(lambda self: self.flags[4].value)
    nextEventTime = property(lambda self: self.next_time.value)


class MeFmu:
    """The Model Exchange calls of one Fmu (FMI 2.0) or Fmu3 (FMI 3.0) instantiated with
    interface="me", on preallocated ctypes arrays: each method is one call of either version,
    bound once here."""

    def __init__(self, fmu: Fmu):
        if fmu.interface != "me":
            raise ValueError(f"{fmu.name}: instantiated as {fmu.interface}, not as Model Exchange")
        self.fmu, self.dll, self.c = fmu, fmu.dll, fmu.c
        self.nx = len(fmu.md.derivatives)
        self.ni = int(fmu.md.numberOfEventIndicators or 0)
        self._x = (ctypes.c_double * max(self.nx, 1))()
        self._dx = (ctypes.c_double * max(self.nx, 1))()
        self._z = (ctypes.c_double * max(self.ni, 1))()
        v3 = fmu.fmi == 3
        self.prefix = p = "fmi3" if v3 else "fmi2"
        #: The name of each call in this FMI version (for the errors).
        self.names = {k: p + k for k in ("SetTime", "SetContinuousStates", "GetContinuousStates",
                                          "GetEventIndicators", "EnterEventMode", "EnterContinuousTimeMode",
                                          "CompletedIntegratorStep")}
        self.names["GetDerivatives"] = "fmi3GetContinuousStateDerivatives" if v3 else "fmi2GetDerivatives"
        self.names["NewDiscreteStates"] = "fmi3UpdateDiscreteStates" if v3 else "fmi2NewDiscreteStates"
        self._f = {k: getattr(self.dll, name) for k, name in self.names.items()}
        if v3:
            self._info = _EventInfo3()
            self._info_args = self._info.args
            self._enter, self._terminate = ctypes.c_bool(False), ctypes.c_bool(False)
        else:
            self._info = fmi2EventInfo()
            self._info_args = (ctypes.byref(self._info),)
            self._enter, self._terminate = ctypes.c_int(0), ctypes.c_int(0)
        self._step_args = (1, ctypes.byref(self._enter), ctypes.byref(self._terminate))

    def _check(self, status: int, call: str):
        if status > 1:
            self.fmu.check(status, self.names[call])

    def set_time(self, t: float):
        self._check(self._f["SetTime"](self.c, t), "SetTime")

    def set_states(self, x) -> None:
        for k in range(self.nx):
            self._x[k] = x[k]
        self._check(self._f["SetContinuousStates"](self.c, self._x, self.nx), "SetContinuousStates")

    def states(self) -> list[float]:
        self._check(self._f["GetContinuousStates"](self.c, self._x, self.nx), "GetContinuousStates")
        return list(self._x[:self.nx])

    def derivatives(self) -> list[float]:
        self._check(self._f["GetDerivatives"](self.c, self._dx, self.nx), "GetDerivatives")
        return self._dx[:self.nx]

    def indicators(self) -> list[float]:
        if self.ni == 0:
            return []
        self._check(self._f["GetEventIndicators"](self.c, self._z, self.ni), "GetEventIndicators")
        return list(self._z[:self.ni])

    def enter_event_mode(self):
        self._check(self._f["EnterEventMode"](self.c), "EnterEventMode")

    def new_discrete_states(self):
        """fmi2NewDiscreteStates or fmi3UpdateDiscreteStates: the answer under fmi2EventInfo's
        field names."""
        self._check(self._f["NewDiscreteStates"](self.c, *self._info_args), "NewDiscreteStates")
        return self._info

    def enter_continuous_time_mode(self):
        self._check(self._f["EnterContinuousTimeMode"](self.c), "EnterContinuousTimeMode")

    def completed_integrator_step(self) -> tuple[bool, bool]:
        self._check(self._f["CompletedIntegratorStep"](self.c, *self._step_args), "CompletedIntegratorStep")
        return bool(self._enter.value), bool(self._terminate.value)


def _terminated(me: MeFmu, call: str, t: float) -> FmuCallError:
    log = "; ".join(me.fmu.messages) or "no message logged (instantiate with logging=True to see the reason)"
    return FmuCallError(f"{me.fmu.name}: {me.names[call]} at t = {t:.12g} returned terminateSimulation = "
                        f"{me.prefix}True: {log}")


def _crossed(z0, z1) -> bool:
    """An indicator changed its domain (z > 0 against z <= 0)."""
    return any((a > 0) != (b > 0) for a, b in zip(z0, z1))


class MeRecorder(Recorder):
    """The Co-Simulation Recorder's rows for the Model Exchange loop: cycles.csv rows, and trace
    rows every `record_dt` seconds from each cycle's start (the instants of the Co-Simulation
    trace: record_every*step_size), the cycle end excluded, in the cycles `record_cycles` (all
    if empty; none if record_dt is None)."""

    def __init__(self, controller: Fmu, record_dt: float | None, record_cycles: Iterable[int] = ()):
        self._owner = SimpleNamespace(controller=controller)
        super().__init__(self._owner, 0, record_cycles)
        self.record_dt = record_dt

    def records(self, cycle: int) -> bool:
        return self.record_dt is not None and (not self.record_cycles or cycle in self.record_cycles)

    def sample(self, t: float, cycle: int, y) -> None:
        row = (t, cycle, y[0], y[1], y[2], y[3], *self._get_trace())
        for col, value in zip(self._columns, row):
            col.append(value)

    def end_of_cycle(self, y) -> None:
        self._z_end, self._y_end = tuple(self._get_z()), tuple(y)

    def finish_cycle(self, cycle: int) -> None:
        self.cycle_finished(self._owner, cycle)


class MeLoop:
    """Plant and controller as Model Exchange, initialized and in Continuous-Time Mode."""

    def __init__(self, plant: Fmu, controller: Fmu, rtol: float = RTOL, atol: float = ATOL,
                 max_step: float = MAX_STEP):
        self.plant, self.controller = MeFmu(plant), MeFmu(controller)
        if (self.plant.nx, self.controller.nx) != (PLANT_STATES, CONTROLLER_STATES):
            raise ValueError(f"the Model Exchange loop integrates the plant's {PLANT_STATES} states and the "
                             f"controller's {CONTROLLER_STATES}; {plant.name} has {self.plant.nx} and "
                             f"{controller.name} has {self.controller.nx}")
        self.rtol, self.atol, self.max_step = rtol, atol, max_step
        self._get_y = plant.real_getter(MEASURED)
        self._set_y = controller.real_setter(MEASURED)
        self._get_u = controller.real_getter((U,))
        self._set_u = plant.real_setter((U,))
        self._set_plant_cycle = plant.integer_setter(CYCLE)
        self._set_controller_cycle = controller.integer_setter(CYCLE)
        self.t, self.cycle = 0.0, 0
        self.x = np.zeros(PLANT_STATES + CONTROLLER_STATES)
        #: The plant outputs and the u last passed on.
        self.y, self.u = (math.nan,) * 4, math.nan
        self.next_event: float | None = None
        self.controller_event: float | None = None
        self.z: list[float] = []
        self.cycle_time = math.nan
        self.recorder: MeRecorder | None = None
        self.stats = {"accepted_steps": 0, "evaluations": 0, "time_events": 0,
                      "state_events": 0, "step_events": 0}

    @classmethod
    def initialize(cls, plant: Fmu, controller: Fmu, plant_parameters: Mapping, controller_parameters: Mapping,
                   rtol: float = RTOL, atol: float = ATOL, max_step: float = MAX_STEP) -> MeLoop:
        """Set up both instances (just instantiated as Model Exchange), set their parameters,
        initialize them with the initial exchange, run the initial event iteration and enter
        Continuous-Time Mode."""
        loop = cls(plant, controller, rtol, atol, max_step)
        for fmu, params in ((plant, plant_parameters), (controller, controller_parameters)):
            fmu.setup(0.0, None)
            fmu.set_parameters(params)
            fmu.enter_init()
        loop._exchange(False)
        plant.exit_init()
        controller.exit_init()
        loop.cycle_time = float(controller.get(CYCLE_TIME))
        loop._event_iteration(None)
        return loop

    # --- the exchange and the right-hand side ------------------------------------------------------
    def _exchange(self, only_changed: bool) -> bool:
        y = tuple(self._get_y())
        changed = False
        if not only_changed or y != self.y:
            self._set_y((ctypes.c_double * 4)(*y))
            self.y, changed = y, True
        u = self._get_u()[0]
        if not only_changed or u != self.u:
            self._set_u((ctypes.c_double * 1)(u))
            self.u, changed = u, True
        return changed

    def _place(self, t: float, x) -> None:
        self.plant.set_time(t)
        self.controller.set_time(t)
        self.plant.set_states(x[:PLANT_STATES])
        self.controller.set_states(x[PLANT_STATES:])

    def _evaluate(self, t: float, x) -> None:
        self._place(t, x)
        self._exchange(False)

    def _rhs(self, t: float, x) -> np.ndarray:
        self.stats["evaluations"] += 1
        self._evaluate(t, x)
        return np.array([*self.plant.derivatives(), *self.controller.derivatives()])

    # --- events --------------------------------------------------------------------------------------
    def _event_iteration(self, cycle: int | None) -> None:
        if cycle is not None:
            self._set_plant_cycle(cycle)
            self._set_controller_cycle(cycle)
        for _ in range(MAX_EVENT_ITERATIONS):
            needed, times = False, {}
            for me in (self.plant, self.controller):
                info = me.new_discrete_states()
                if info.terminateSimulation:
                    raise _terminated(me, "NewDiscreteStates", self.t)
                needed |= bool(info.newDiscreteStatesNeeded)
                if info.nextEventTimeDefined:
                    times[me] = info.nextEventTime
            # The last answer is in force: an event makes an earlier announcement obsolete.
            self.controller_event = times.get(self.controller)
            self.next_event = min(times.values()) if times else None
            if not self._exchange(True) and not needed:
                break
        else:
            raise RuntimeError(f"the event iteration at t = {self.t:.12g} did not converge in "
                               f"{MAX_EVENT_ITERATIONS} rounds")
        self.plant.enter_continuous_time_mode()
        self.controller.enter_continuous_time_mode()
        self.x = np.array(self.plant.states() + self.controller.states())
        self.z = self.plant.indicators()

    def _event_at(self, t: float, x, cycle: int | None = None) -> None:
        self.t, self.x = t, np.array(x)
        self.plant.enter_event_mode()
        self.controller.enter_event_mode()
        self._event_iteration(cycle)

    def _completed(self) -> bool:
        """fmi2CompletedIntegratorStep on both: enterEventMode of either; the FMU that asks to end
        the simulation is named with what it logged."""
        enter = False
        for me in (self.plant, self.controller):
            e, terminate = me.completed_integrator_step()
            if terminate:
                raise _terminated(me, "CompletedIntegratorStep", self.t)
            enter |= e
        return enter

    def _locate(self, t0: float, t1: float, dense) -> tuple[float, np.ndarray]:
        """The state event in the step [t0, t1]: bisection in time on the step's dense output to
        1e-13 relative; the first point found past the crossing."""
        self._place(t0, dense(t0))
        z0 = self.plant.indicators()
        a, b = t0, t1
        while b - a > 1e-13 * max(abs(t1), 1.0):
            m = 0.5 * (a + b)
            self._place(m, dense(m))
            if _crossed(z0, self.plant.indicators()):
                b = m
            else:
                a = m
        return b, dense(b)

    # --- the cycle ---------------------------------------------------------------------------------
    def _advance_to(self, t_end: float) -> bool:
        """Integrate towards t_end (the next announced event): True when it is reached (the FMUs
        hold the state there with the inputs passed on), False after a state or step event
        before it was handled (the FMUs may have announced a new next event time)."""
        cycle, rec = self.cycle + 1, self.recorder
        recording = rec is not None and rec.records(cycle)
        solver = DOP853(self._rhs, self.t, self.x, t_end, max_step=self.max_step, rtol=self.rtol, atol=self.atol)
        while solver.status == "running":
            message = solver.step()
            if solver.status == "failed":
                raise RuntimeError(f"the Model Exchange solver (scipy DOP853, rtol {self.rtol:g}) failed at "
                                   f"t = {solver.t:.12g}: {message}")
            t_old, t, x = solver.t_old, solver.t, solver.y
            self._place(t, x)
            z = self.plant.indicators()
            if _crossed(self.z, z):
                self.stats["state_events"] += 1
                dense = solver.dense_output()
                te, xe = self._locate(t_old, t, dense)
                if recording:
                    self._sample(t_old, te, dense, cycle)
                self.t = te
                try:  # the inputs at the event, unless the plant refuses its outputs past the crossing
                    self._evaluate(te, xe)
                except FmuCallError as e:
                    if "returned Discard" not in str(e):
                        raise
                    self._place(te, xe)
                self._completed()
                self._event_at(te, xe)
                return False
            self.z = z
            if recording:
                self._sample(t_old, t, solver.dense_output, cycle)
            self._evaluate(t, x)
            enter = self._completed()
            self.stats["accepted_steps"] += 1
            if enter and t < t_end * (1 - 1e-12):  # at t_end the step event is the time event's
                self.stats["step_events"] += 1
                self._event_at(t, x)
                return False
        self.t, self.x = t_end, np.array(solver.y)
        self._evaluate(t_end, self.x)
        return True

    def _sample(self, t_old: float, t: float, dense, cycle: int) -> None:
        """The trace samples due in (t_old, t] from the step's dense output (`dense` is the
        interpolant or a function that makes it), never one before t_old."""
        dt, t_end = self.recorder.record_dt, self.controller_event
        while True:
            ts = self._cycle_start + self._next_sample * dt
            if ts > t or t_end is None or ts >= t_end - 0.5 * dt:
                return
            self._next_sample += 1
            if ts < t_old:
                continue
            if not isinstance(dense, DenseOutput):
                dense = dense()
            self._evaluate(ts, dense(ts))
            self.recorder.sample(ts, cycle, self.y)

    def run_cycle(self) -> None:
        """Integrate to the controller's cycle end (handling the events before it, after which the
        FMUs may announce new times), then the time event with the new `cycle`. Another FMU's time
        event before it is an event without a new `cycle`."""
        cycle = self.cycle + 1
        self._cycle_start, self._next_sample = self.t, 1
        for _ in range(MAX_EVENTS_PER_CYCLE):
            if self.next_event is None:
                raise RuntimeError(f"controller: no next event time announced at t = {self.t:.12g}")
            t_next = self.next_event
            if not self._advance_to(t_next):
                continue
            self.stats["time_events"] += 1
            if self.controller_event != t_next:
                self._event_at(t_next, self.x)
                continue
            if self.recorder is not None:
                self.recorder.end_of_cycle(self.y)
            self._event_at(t_next, self.x, cycle)
            self.cycle = cycle
            if self.recorder is not None:
                self.recorder.finish_cycle(cycle)
            return
        raise RuntimeError(f"more than {MAX_EVENTS_PER_CYCLE} events in cycle {cycle} (t = {self.t:.12g}): the "
                           f"FMUs' events chatter")

    def run_cycles(self, n: int) -> None:
        for _ in range(n):
            self.run_cycle()


__all__ = ["MeLoop", "MeRecorder", "MeFmu", "RTOL", "ATOL", "MAX_STEP", "STATUS"]
