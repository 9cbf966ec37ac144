"""The loop: the plant and the controller exchanging their signals at every communication
point, with the cycle event on the step that ends at each cycle boundary. The one loop of the
Python side (the Rust side has its own in the `cosim` crate: the same calls in the same order).

Per macro step from t with the default coupling "derivatives" (Gauss-Seidel, plant first; no
call outside the FMI 2.0 state machine):

    [event step only] plant.cycle = controller.cycle = I     (the step that ends at I*t_f)
    plant.doStep(t, h)                       -> x, v, acc, i at t + h
    controller.setReal(x, v, acc, i); controller.doStep(t, h)
                                             -> u, u', u'' at t + h
    plant.setReal(u); plant.setRealInputDerivatives(u', u'')

"held" is the same without the derivatives; "jacobi" is what the co-simulation engines do
(libcosim, Ecos, fmpy's simulate_ssp): both step from the values of t, u held over the step:

    [event step only] plant.cycle = controller.cycle = I
    controller.setReal(x, v, acc, i at t); plant.doStep(t, h); controller.doStep(t, h)
    x, v, acc, i at t + h;  plant.setReal(u at t + h)

The coupling (what the master does with the controller's output u) is the same concept as the
controller's `coupling` parameter: with a held coupling that parameter is set to match
(2 jacobi, 3 held) unless the controller parameters name it.

The FMUs may be FMI 2.0 (em_mes.fmu.Fmu) or FMI 3.0 Co-Simulation (em_mes.fmu.Fmu3: the same
calls as fmi3GetFloat64, fmi3SetFloat64, fmi3SetInt32, fmi3DoStep); FMI 3.0 has no
fmi3SetInputDerivatives, so there only the held couplings run ("derivatives" is refused). With
`plant_clock` the FMI 3.0 plant's boundary is its input clock `cycle_reset` instead of the Int32
`cycle`: after the plant's event step, fmi3EnterEventMode, fmi3SetClock(cycle_reset),
fmi3UpdateDiscreteStates, fmi3EnterStepMode, then its outputs are read (the same reset at the
same point: the plant's outputs are those of the `cycle` path, bit for bit).

With `clocks` (FMI 3.0, all three FMUs) the cycle boundary is a clock on both sides: the cycle
counter FMU (`cycle_counter`) is stepped first, and the fmi3DoStep that ends at a boundary returns
eventHandlingNeeded with its output clock `cycle_tick` active (fmi3GetClock in its Event Mode).
That tick raises the input clocks `cycle_reset` of the plant and of the controller, after their
steps of the same interval; the Int32 `cycle` of neither is set. Held order:

    counter.doStep(t, h) -> cycle_tick?      (Event Mode, fmi3GetClock, Update, Step Mode)
    plant.doStep(t, h); controller.setReal(x, v, acc, i at t + h); controller.doStep(t, h)
    [tick] plant: Event Mode, fmi3SetClock(cycle_reset), Update, Step Mode -> the reset state
    [tick] controller: Event Mode, setReal(the reset state), fmi3SetClock(cycle_reset), Update,
           Step Mode (the step that ended here done again as the one that sees a new `cycle`)
    plant.setReal(u at t + h)

(Jacobi: the same events after both steps, the controller's inputs those of t.) Both FMUs end
the cycle as on the Int32 path, bit for bit (tests/test_fmi3.py). A tick the loop's own
schedule of the boundaries does not expect (or a boundary without a tick) ends the run with both
times named.

Why the reset is raised for the step that ends at the boundary and why the derivatives are
forwarded: docs/design.md. What a caller wants beyond the exchange of the signals (recording, an external
tuner deciding the next gains) is a `Hook`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterable, Mapping, Sequence

from . import scenario
from .fmu import Fmu

#: The plant outputs the controller measures (plant -> controller, same names on both).
MEASURED = ("x", "v", "acc", "i")
#: The coil voltage (controller -> plant), the cycle counter input of both, the cycle length.
U, CYCLE, CYCLE_TIME = "u", "cycle", "cycle_time"
#: The FMI 3.0 input clock of the cycle boundary of the plant (the reset a new `cycle` also
#: does) and of the controller (the cycle end a new `cycle` also does).
CYCLE_RESET = "cycle_reset"
#: The cycle counter's FMI 3.0 output clock, ticking at the end of the step that ends a cycle.
CYCLE_TICK = "cycle_tick"
#: What the master does with u, and the controller's `coupling` parameter that matches each.
COUPLINGS = scenario.COUPLINGS
#: The controller outputs of a trace sample.
TRACE_OUTPUTS = ("u", "x_ref", "v_ref", "a_ref", "z1", "z2", "z3")
#: The columns of trace.csv: the sample time, the cycle, the plant outputs, TRACE_OUTPUTS.
TRACE_COLUMNS = ("t", "cycle", *MEASURED, *TRACE_OUTPUTS)


@dataclass
class CycleRow:
    """One finished cycle: the gains it ran with, its cost and where it landed (cycles.csv)."""

    cycle: int
    K1: float
    K2: float
    K3: float
    k: float
    K1_candidate: float
    K2_candidate: float
    K3_candidate: float
    k_candidate: float
    #: The safeguard refused the candidate the cycle was to run with.
    gains_rejected: bool
    #: The cost the controller computed for this cycle at its end.
    Q: float
    #: The tracking error and the state at the last communication point before the reset.
    z1_end: float
    z2_end: float
    z3_end: float
    x_end: float
    v_end: float


#: The columns of cycles.csv.
CYCLE_COLUMNS = tuple(f.name for f in fields(CycleRow))
#: The controller outputs of the gains a cycle ran with and the learner's proposal: the gain
#: fields of CycleRow, which are the outputs' names.
GAIN_OUTPUTS = CYCLE_COLUMNS[1:9]


def steps_per_cycle(cycle_time: float, h: float) -> int:
    """The steps of h in a cycle (Python's round: half to even), checked to divide it."""
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"step_size {h} s must be positive")
    steps = round(cycle_time / h)
    if steps < 1 or not math.isclose(steps * h, cycle_time, rel_tol=1e-9):
        raise ValueError(f"step_size {h!r} s does not divide cycle_time {cycle_time!r} s")
    return steps


def check_coupling(plant: Fmu, controller: Fmu, coupling: str) -> None:
    """The coupling "derivatives" needs fmi2SetRealInputDerivatives: FMI 3.0 has no
    fmi3SetInputDerivatives, so on FMI 3.0 only the held couplings run."""
    if coupling == "derivatives" and 3 in (plant.fmi, controller.fmi):
        raise ValueError('coupling "derivatives" forwards du/dt and d2u/dt2 to the plant with '
                         "fmi2SetRealInputDerivatives, which FMI 3.0 does not have (no fmi3SetInputDerivatives): "
                         'on FMI 3.0 use coupling "held" (plant first, u held) or "jacobi"')


class Hook:
    """What the loop does between two communication points besides the exchange. Override
    what you need; the defaults do nothing."""

    def before_event(self, loop: Loop, cycle: int) -> None:
        """Before the step that carries cycle `cycle`'s event: the last communication point
        before the reset, where an external tuner sets the next cycle's gains."""

    def step_finished(self, loop: Loop, cycle: int, k: int) -> None:
        """After macro step k (0-based within cycle `cycle`); `loop.y` holds the plant outputs
        exchanged at its end (the same ctypes array every step: copy it to keep it)."""

    def cycle_finished(self, loop: Loop, cycle: int) -> None:
        """After the event step of cycle `cycle` (the controller has finished it)."""


class Loop:
    """Plant and controller in Step Mode, exchanging their signals."""

    def __init__(self, plant: Fmu, controller: Fmu, h: float, cycle_time: float, k: int = 0, cycle: int = 0,
                 coupling: str = "derivatives", plant_clock: bool = False, counter: Fmu | None = None):
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling {coupling!r} is not one of {sorted(COUPLINGS)}")
        #: The clock path (`counter` given): the counter's output clock CYCLE_TICK raises the
        #: input clocks CYCLE_RESET of the plant and the controller.
        self.counter = counter
        self.clocks = counter is not None
        if self.clocks:
            for fmu in (plant, controller, counter):
                if fmu.fmi != 3:
                    raise ValueError(f"{fmu.name}: the clocks are FMI 3.0's: the FMU is FMI {fmu.fmi}")
            self._counter_step = counter.ticker(CYCLE_TICK)
            self._controller_event = controller.clock_event_with(CYCLE_RESET, MEASURED)
            plant_clock = True
        #: The plant's cycle boundary through its FMI 3.0 input clock CYCLE_RESET (Event Mode
        #: after the step that ends at the boundary) instead of its Int32 `cycle`.
        self.plant_clock = plant_clock
        if plant_clock:
            if plant.fmi != 3:
                raise ValueError(f"{plant.name}: the clock '{CYCLE_RESET}' is FMI 3.0's: the plant is FMI {plant.fmi}")
            self._plant_event = plant.clock_event(CYCLE_RESET)
        self.plant, self.controller = plant, controller
        self.h, self.cycle_time = h, cycle_time
        self.steps = steps_per_cycle(cycle_time, h)
        #: Macro steps done since initialization (t = k h) and cycles completed.
        self.k, self.cycle = k, cycle
        self.coupling = coupling
        self._get_y = plant.real_getter(MEASURED)
        self._set_y = controller.real_setter(MEASURED)
        self._get_u = controller.real_getter((U,))
        self._set_u = plant.real_setter((U,))
        if coupling == "derivatives":
            check_coupling(plant, controller, coupling)
            self._get_du = controller.derivative_getter(U, (1, 2))
            self._set_du = plant.derivative_setter(U, (1, 2))
        self._set_plant_cycle = plant.integer_setter(CYCLE)
        self._set_controller_cycle = controller.integer_setter(CYCLE)
        self._plant_step, self._controller_step = plant.stepper(), controller.stepper()
        #: The plant outputs at the last communication point (a ctypes array, overwritten).
        self.y = None
        #: Where the last macro step started (it ended at step_start + h).
        self.step_start = 0.0

    @classmethod
    def initialize(cls, plant: Fmu, controller: Fmu, plant_parameters: Mapping, controller_parameters: Mapping,
                   h: float, coupling: str = "derivatives", plant_clock: bool = False,
                   counter: Fmu | None = None) -> Loop:
        """Set up both instances (just instantiated), set their parameters, and initialize them
        with the initial exchange in Initialization Mode (plant outputs -> controller inputs ->
        controller u -> plant u), where interleaving set and get is legal. A `counter` (the
        clock path) is initialized after them with the controller's cycle_time."""
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling {coupling!r} is not one of {sorted(COUPLINGS)}")
        check_coupling(plant, controller, coupling)
        if "coupling" not in controller_parameters:  # (the FMU's default is 4, automatic)
            controller_parameters = {**controller_parameters, "coupling": COUPLINGS[coupling]}
        for fmu, params in ((plant, plant_parameters), (controller, controller_parameters)):
            fmu.setup(0.0, None)
            fmu.set_parameters(params)
            fmu.enter_init()
        y = plant.real_getter(MEASURED)()
        controller.real_setter(MEASURED)(y)
        plant.real_setter((U,))(controller.real_getter((U,))())
        plant.exit_init()
        controller.exit_init()
        cycle_time = float(controller.get(CYCLE_TIME))
        if counter is not None:
            counter.setup(0.0, None)
            counter.set_parameters({CYCLE_TIME: cycle_time})
            counter.enter_init()
            counter.exit_init()
        loop = cls(plant, controller, h, cycle_time, coupling=coupling, plant_clock=plant_clock, counter=counter)
        if coupling == "derivatives":
            loop._set_du(loop._get_du())
        loop.y = y
        return loop

    def now(self) -> float:
        """The current communication point."""
        return self.k * self.h

    def step(self, event: int | None = None) -> None:
        """One macro step from the current communication point; `event` is the new value of both
        FMUs' `cycle` input when this step ends at a cycle boundary."""
        t, h = self.k * self.h, self.h
        if self.clocks:
            return self._clock_step(t, h, event)
        clock = event is not None and self.plant_clock
        if event is not None:
            if not clock:
                self._set_plant_cycle(event)
            self._set_controller_cycle(event)
        if self.coupling == "jacobi":
            self._set_y(self.y)
            self._plant_step(t, h)
            if clock:
                self._plant_event()
            self._controller_step(t, h)
            y = self._get_y()
        else:
            self._plant_step(t, h)
            if clock:
                self._plant_event()
            y = self._get_y()
            self._set_y(y)
            self._controller_step(t, h)
        self._set_u(self._get_u())
        if self.coupling == "derivatives":
            self._set_du(self._get_du())
        self.y = y
        self.step_start = t
        self.k += 1

    def _clock_step(self, t: float, h: float, event: int | None) -> None:
        """One macro step of the clock path (see the module): the counter's tick raises the
        plant's and the controller's input clocks after their steps."""
        tick = self._counter_step(t, h)
        if tick != (event is not None):
            raise RuntimeError(
                f"{self.counter.name}: its output clock {CYCLE_TICK} "
                + (f"ticked at t = {t + h:.9g} s, which is not a cycle boundary of the loop (cycle_time "
                   f"{self.cycle_time:g} s, {self.steps} steps)" if tick else
                   f"did not tick at the cycle boundary t = {t + h:.9g} s"))
        if self.coupling == "jacobi":
            self._set_y(self.y)
            self._plant_step(t, h)
            self._controller_step(t, h)
            if tick:
                self._plant_event()
                self._controller_event(None)
            y = self._get_y()
        else:
            self._plant_step(t, h)
            y = self._get_y()
            self._set_y(y)
            self._controller_step(t, h)
            if tick:
                self._plant_event()
                y = self._get_y()
                self._controller_event(y)
        self._set_u(self._get_u())
        self.y = y
        self.step_start = t
        self.k += 1

    def run_cycle(self, hooks: Sequence[Hook] = ()) -> None:
        """One whole cycle: its steps, the last one carrying the event."""
        cycle = self.cycle + 1
        steps, step = self.steps, self.step
        finished = [h.step_finished for h in hooks if type(h).step_finished is not Hook.step_finished]
        for k in range(steps - 1):
            step()
            for f in finished:
                f(self, cycle, k)
        for hook in hooks:
            hook.before_event(self, cycle)
        step(cycle)
        for f in finished:
            f(self, cycle, steps - 1)
        self.cycle = cycle
        for hook in hooks:
            hook.cycle_finished(self, cycle)

    def run_cycles(self, n: int, hooks: Sequence[Hook] = ()) -> None:
        for _ in range(n):
            self.run_cycle(hooks)


class Recorder(Hook):
    """The standard recording hook: a CycleRow per cycle, and trace samples every `record_every`
    macro steps of the cycles in `record_cycles` (all if empty; none if record_every is 0),
    never on the event step (its outputs are the reset state)."""

    def __init__(self, loop: Loop, record_every: int, record_cycles: Iterable[int] = ()):
        c = loop.controller
        self.record_every, self.record_cycles = int(record_every), set(record_cycles)
        self.cycles: list[CycleRow] = []
        self.trace: dict[str, list] = {col: [] for col in TRACE_COLUMNS}
        self._get_gains = c.real_getter(GAIN_OUTPUTS)
        self._get_q = c.real_getter(("Q",))
        self._get_z = c.real_getter(("z1", "z2", "z3"))
        self._get_trace = c.real_getter(TRACE_OUTPUTS)
        self.gains = tuple(self._get_gains())
        self.rejected = bool(c.get("gains_rejected"))
        self._z_end = self._y_end = (math.nan,) * 4
        self._recording = False
        self._columns = [self.trace[col] for col in TRACE_COLUMNS]
        #: Called with each CycleRow (a progress bar).
        self.on_cycle = None

    def step_finished(self, loop: Loop, cycle: int, k: int) -> None:
        steps = loop.steps
        if k == 0:
            self._recording = self.record_every > 0 and (not self.record_cycles or cycle in self.record_cycles)
        if k == steps - 2 or steps == 1:
            # The last communication point before the reset: the cycle's end.
            self._z_end, self._y_end = tuple(self._get_z()), tuple(loop.y)
        if self._recording and (k + 1) % self.record_every == 0 and k != steps - 1:
            y = loop.y
            row = (loop.step_start + loop.h, cycle, y[0], y[1], y[2], y[3], *self._get_trace())
            for col, value in zip(self._columns, row):
                col.append(value)

    def cycle_finished(self, loop: Loop, cycle: int) -> None:
        after = tuple(self._get_gains())
        row = CycleRow(cycle, *self.gains, self.rejected, self._get_q()[0], *self._z_end[:3],
                       self._y_end[0], self._y_end[1])
        self.cycles.append(row)
        self.gains, self.rejected = after, bool(loop.controller.get("gains_rejected"))
        if self.on_cycle is not None:
            self.on_cycle(row)
