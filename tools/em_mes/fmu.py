"""One FMU instance for the fmpy master: name-based access for setup and recording,
preallocated ctypes calls on fmpy's bindings for the hot path (3-4x faster than FMU2Slave's
convenience methods), and a strict mode in which every call first goes through an independent
model of the FMI 2.0 rules ([`StateMachine`]) that raises StrictViolation on any call the
standard does not allow.

`Fmu` is an FMI 2.0 instance (FMU2Slave, or FMU2Model for em_mes.me_loop); `Fmu3` is an FMI
3.0 Co-Simulation instance (FMU3Slave) with the same methods, so that em_mes.loop drives both;
`open_fmu` picks the one the modelDescription's fmiVersion names.
"""

from __future__ import annotations

import collections
import ctypes
from pathlib import Path
from typing import Callable, Iterable, Sequence

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class FmuCallError(RuntimeError):
    """An FMU answered a call with a status above Warning."""


class StrictViolation(RuntimeError):
    """The master made a call that the FMI 2.0 state machine does not allow."""


class StateMachine:
    """The FMI 2.0 Co-Simulation rules a master must respect, for one instance."""

    def __init__(self, name: str, md):
        self.name = name
        self.state = "instantiated"
        self.set_since_step = False
        self.time = None
        self.calls = collections.Counter()
        self.vars = {v.valueReference: v for v in md.modelVariables}

    def _fail(self, call: str, why: str):
        raise StrictViolation(f"{self.name}: {call} {why} (state {self.state})")

    def _var(self, call, vr):
        v = self.vars.get(vr)
        if v is None:
            self._fail(call, f"uses unknown value reference {vr}")
        return v

    def setup(self):
        self.calls["setupExperiment"] += 1
        if self.state != "instantiated":
            self._fail("fmi2SetupExperiment", "is allowed only in Instantiated")

    def enter_init(self):
        if self.state != "instantiated":
            self._fail("fmi2EnterInitializationMode", "is allowed only in Instantiated")
        self.state = "initializationMode"

    def exit_init(self):
        if self.state != "initializationMode":
            self._fail("fmi2ExitInitializationMode", "is allowed only in Initialization Mode")
        self.state = "stepComplete"
        self.set_since_step = False

    def set(self, call: str, vrs: Iterable[int], derivative: bool = False):
        self.calls[call] += 1
        if self.state not in ("instantiated", "initializationMode", "stepComplete"):
            self._fail(call, "is not allowed")
        for vr in vrs:
            v = self._var(call, vr)
            if derivative and not (v.causality == "input" and v.type == "Real" and v.variability == "continuous"):
                self._fail(call, f"on '{v.name}': only continuous Real inputs have input derivatives")
            if self.state == "stepComplete":
                ok = v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")
            else:
                ok = v.causality == "input" or v.initial in ("exact", "approx")
            if not ok:
                self._fail(call, f"on '{v.name}' ({v.causality}, {v.variability}) is not allowed")
        if self.state == "stepComplete":
            self.set_since_step = True

    def get(self, call: str, vrs: Iterable[int]):
        self.calls[call] += 1
        if self.state not in ("initializationMode", "stepComplete", "stepFailed", "terminated"):
            self._fail(call, "is not allowed")
        for vr in vrs:
            self._var(call, vr)
        if self.state == "stepComplete" and self.set_since_step:
            self._fail(call, "after fmi2SetXXX without fmi2DoStep in between")

    def do_step(self, tc: float, h: float):
        self.calls["fmi2DoStep"] += 1
        if self.state != "stepComplete":
            self._fail("fmi2DoStep", "is allowed only in Step Complete")
        if not h > 0:
            self._fail("fmi2DoStep", f"with communicationStepSize {h}")
        if self.time is not None and abs(tc - self.time) > 1e-9 * max(1.0, abs(tc)):
            self._fail("fmi2DoStep", f"at {tc} does not continue the last step, which ended at {self.time}")
        self.time = tc + h
        self.set_since_step = False

    def terminate(self):
        if self.state != "stepComplete":
            self._fail("fmi2Terminate", "is allowed only after a completed step")
        self.state = "terminated"


class Fmu:
    """One FMU instance with name-based access and fast preallocated C calls. `path` is a .fmu
    file or the directory it was extracted to. `interface` is "cs" (Co-Simulation, fmpy's
    FMU2Slave) or "me" (Model Exchange, FMU2Model; its calls are em_mes.me_loop's)."""

    #: The FMI version of the instance's interface.
    fmi = 2

    def __init__(self, path, instance_name: str, strict: bool = False, logging: bool = False,
                 interface: str = "cs"):
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist: build the FMUs with `bash tools/setup.sh`")
        if interface not in ("cs", "me"):
            raise ValueError(f"interface {interface!r} is not 'cs' or 'me'")
        md = read_model_description(str(path))
        if interface == "me" and md.modelExchange is None:
            raise ValueError(f"{path}: the FMU does not declare <ModelExchange>")
        if interface == "me" and strict:
            raise ValueError("strict mode checks the Co-Simulation state machine only")
        self._describe(path, md, instance_name, strict)
        self.interface = interface
        self.unzip = str(self.path) if self.path.is_dir() else extract(str(self.path))
        kind, identifier = ((FMU2Slave, md.coSimulation.modelIdentifier) if interface == "cs"
                            else (FMU2Model, md.modelExchange.modelIdentifier))
        self.slave = kind(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=identifier,
            instanceName=instance_name,
        )
        # Keep the callbacks alive as long as the instance.
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=logging)
        self.dll = self.slave.dll
        self.c = self.slave.component

    def _describe(self, path: Path, md, instance_name: str, strict: bool) -> None:
        self.path, self.md, self.name = path, md, instance_name
        self.vars = {v.name: v for v in md.modelVariables}
        self.messages = collections.deque(maxlen=20)
        self.checker = StateMachine(instance_name, md) if strict else None

    @classmethod
    def attach(cls, slave: FMU2Slave, md, instance_name: str, strict: bool = False) -> Fmu:
        """An instance someone else instantiated (with their own callbacks: its messages are not
        quoted in the errors). Closing it is theirs too."""
        self = cls.__new__(cls)
        self._describe(Path(slave.unzipDirectory), md, instance_name, strict)
        self.interface = "cs"
        self.unzip, self.slave, self._callbacks = slave.unzipDirectory, slave, None
        self.dll, self.c = slave.dll, slave.component
        return self

    def _log(self, env, instance, status, category, message):
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {message.decode(errors='replace')}")

    def var(self, name: str):
        try:
            return self.vars[name]
        except KeyError:
            raise KeyError(f"{self.name}: no variable '{name}' (have: {', '.join(self.vars)})") from None

    def check(self, status: int, call: str, names: Sequence[str] = ()):
        if status > 1:
            what = f"({', '.join(names)})" if names else ""
            log = "; ".join(self.messages) or "no message logged"
            raise FmuCallError(f"{self.name}: {call}{what} returned {STATUS[status]}: {log}")

    # --- name-based access (setup, recording; not the hot path) -----------------------------
    def set(self, name: str, value) -> None:
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.valueReference)
        if v.type == "Real":
            call, arr = "fmi2SetReal", (ctypes.c_double * 1)(float(value))
        elif v.type == "Integer":
            call, arr = "fmi2SetInteger", (ctypes.c_int * 1)(int(value))
        elif v.type == "Boolean":
            call, arr = "fmi2SetBoolean", (ctypes.c_int * 1)(1 if value else 0)
        else:
            raise TypeError(f"{self.name}: '{name}' is a {v.type} variable")
        if self.checker:
            self.checker.set(call, [v.valueReference])
        self.check(getattr(self.dll, call)(self.c, vr, 1, arr), call, [name])

    def get(self, name: str):
        v = self.var(name)
        vr = (ctypes.c_uint * 1)(v.valueReference)
        call, arr = {
            "Real": ("fmi2GetReal", (ctypes.c_double * 1)()),
            "Integer": ("fmi2GetInteger", (ctypes.c_int * 1)()),
            "Boolean": ("fmi2GetBoolean", (ctypes.c_int * 1)()),
        }[v.type]
        if self.checker:
            self.checker.get(call, [v.valueReference])
        self.check(getattr(self.dll, call)(self.c, vr, 1, arr), call, [name])
        return bool(arr[0]) if v.type == "Boolean" else arr[0]

    def set_parameters(self, params: dict) -> None:
        for name, value in params.items():
            self.set(name, value)

    # --- preallocated calls (the hot path) -----------------------------------------------------
    # Each returns a function that makes one C call. The getters return the same ctypes array
    # on every call, overwritten by the next one: copy it (tuple(...)) to keep the values.
    def real_getter(self, names: Sequence[str]) -> Callable[[], ctypes.Array]:
        vrs = [self.var(n).valueReference for n in names]
        vr, out, n = (ctypes.c_uint * len(vrs))(*vrs), (ctypes.c_double * len(vrs))(), len(vrs)
        f, c, check, checker = self.dll.fmi2GetReal, self.c, self.check, self.checker

        def get():
            if checker:
                checker.get("fmi2GetReal", vrs)
            status = f(c, vr, n, out)
            if status > 1:
                check(status, "fmi2GetReal", names)
            return out

        return get

    def real_setter(self, names: Sequence[str]) -> Callable[[Sequence[float]], None]:
        vrs = [self.var(n).valueReference for n in names]
        vr, n = (ctypes.c_uint * len(vrs))(*vrs), len(vrs)
        f, c, check, checker = self.dll.fmi2SetReal, self.c, self.check, self.checker

        def set_(values):
            if checker:
                checker.set("fmi2SetReal", vrs)
            status = f(c, vr, n, values)
            if status > 1:
                check(status, "fmi2SetReal", names)

        return set_

    def derivative_getter(self, name: str, orders: Sequence[int]) -> Callable[[], ctypes.Array]:
        vrs = [self.var(name).valueReference] * len(orders)
        vr, order = (ctypes.c_uint * len(vrs))(*vrs), (ctypes.c_int * len(orders))(*orders)
        out, n = (ctypes.c_double * len(vrs))(), len(vrs)
        f, c, check, checker = self.dll.fmi2GetRealOutputDerivatives, self.c, self.check, self.checker

        def get():
            if checker:
                checker.get("fmi2GetRealOutputDerivatives", vrs)
            status = f(c, vr, n, order, out)
            if status > 1:
                check(status, "fmi2GetRealOutputDerivatives", [name])
            return out

        return get

    def derivative_setter(self, name: str, orders: Sequence[int]) -> Callable[[Sequence[float]], None]:
        vrs = [self.var(name).valueReference] * len(orders)
        vr, order, n = (ctypes.c_uint * len(vrs))(*vrs), (ctypes.c_int * len(orders))(*orders), len(vrs)
        f, c, check, checker = self.dll.fmi2SetRealInputDerivatives, self.c, self.check, self.checker

        def set_(values):
            if checker:
                checker.set("fmi2SetRealInputDerivatives", vrs, derivative=True)
            status = f(c, vr, n, order, values)
            if status > 1:
                check(status, "fmi2SetRealInputDerivatives", [name])

        return set_

    def integer_setter(self, name: str) -> Callable[[int], None]:
        vrs = [self.var(name).valueReference]
        vr, val = (ctypes.c_uint * 1)(*vrs), (ctypes.c_int * 1)()
        f, c, check, checker = self.dll.fmi2SetInteger, self.c, self.check, self.checker

        def set_(value: int):
            if checker:
                checker.set("fmi2SetInteger", vrs)
            val[0] = value
            status = f(c, vr, 1, val)
            if status > 1:
                check(status, "fmi2SetInteger", [name])

        return set_

    def stepper(self) -> Callable[[float, float], None]:
        f, c, check, checker = self.dll.fmi2DoStep, self.c, self.check, self.checker

        def step(tc: float, h: float):
            if checker:
                checker.do_step(tc, h)
            status = f(c, tc, h, 1)
            if status > 1:
                check(status, f"fmi2DoStep(t = {tc:.9g}, h = {h:g})")

        return step

    # --- life cycle ----------------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        if self.checker:
            self.checker.setup()
        self.check(self.dll.fmi2SetupExperiment(self.c, 0, 0.0, start, stop is not None, stop or 0.0), "fmi2SetupExperiment")

    def enter_init(self) -> None:
        if self.checker:
            self.checker.enter_init()
        self.check(self.dll.fmi2EnterInitializationMode(self.c), "fmi2EnterInitializationMode")

    def exit_init(self) -> None:
        if self.checker:
            self.checker.exit_init()
        self.check(self.dll.fmi2ExitInitializationMode(self.c), "fmi2ExitInitializationMode")

    def close(self) -> None:
        try:
            if getattr(self, "interface", "cs") == "me":
                self.dll.fmi2Terminate(self.c)
            elif self.checker is None or self.checker.state == "stepComplete":
                self.dll.fmi2Terminate(self.c)
        finally:
            self.slave.freeInstance()




#: fmpy's type names of the FMI 3.0 variables a master of this project sets and gets, with the
#: C function suffix and the ctypes element type.
_FMI3_TYPES = {
    "Float64": ("Float64", ctypes.c_double),
    "Int32": ("Int32", ctypes.c_int32),
    "Boolean": ("Boolean", ctypes.c_bool),
}


#: The log categories of the statuses above OK (the names of the FMI 3.0 standard's examples,
#: which our FMUs declare).
STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")


class Fmu3(Fmu):
    """One FMI 3.0 Co-Simulation instance (fmpy's FMU3Slave) with the methods of `Fmu`, so that
    em_mes.loop drives it as it drives an FMI 2.0 one; with interface="me" a Model Exchange
    instance (fmpy's FMU3Model), whose calls are em_mes.me_loop's, as for FMI 2.0. Instantiated with eventModeUsed exactly
    when the FMU declares clocks (required then, FMI 3.0 `2_3_common_states.adoc:90`); it then
    enters Event Mode at fmi3ExitInitializationMode, and `exit_init` leaves it for Step Mode
    with fmi3UpdateDiscreteStates and fmi3EnterStepMode. The cycle boundary goes through the
    Int32 `cycle` input, set in Step Mode as in FMI 2.0. FMI 3.0 has no
    fmi3SetInputDerivatives: `derivative_setter` refuses, so that only the held couplings run.
    Errors name the FMU, the call and the variables and quote the FMU's logged reason."""

    fmi = 3

    def __init__(self, path, instance_name: str, strict: bool = False, logging: bool = False,
                 interface: str = "cs"):
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist: build the FMUs with `bash tools/setup.sh`")
        if interface not in ("cs", "me"):
            raise ValueError(f"interface {interface!r} is not 'cs' or 'me'")
        if strict:
            raise ValueError("strict mode checks the FMI 2.0 state machine: it does not apply to FMI 3.0")
        md = read_model_description(str(path))
        if not md.fmiVersion.startswith("3."):
            raise ValueError(f"{path}: an FMI {md.fmiVersion} FMU, not FMI 3.0")
        me = interface == "me"
        if (md.modelExchange if me else md.coSimulation) is None:
            raise ValueError(f"{path}: the FMU does not declare <{'ModelExchange' if me else 'CoSimulation'}>")
        self._describe(path, md, instance_name, False)
        self.interface = interface
        self.unzip = str(self.path) if self.path.is_dir() else extract(str(self.path))
        self.clocks = [v for v in md.modelVariables if v.type == "Clock"]
        # Model Exchange always has Event Mode (em_mes.me_loop runs its event iterations).
        self.event_mode_used = bool(self.clocks) and not me
        if self.event_mode_used and not md.coSimulation.hasEventMode:
            raise ValueError(f"{path}: the FMU has clocks but does not declare hasEventMode")
        self.slave = (FMU3Model if me else FMU3Slave)(
            guid=md.instantiationToken,
            unzipDirectory=self.unzip,
            modelIdentifier=(md.modelExchange if me else md.coSimulation).modelIdentifier,
            instanceName=instance_name,
        )
        self._callbacks = None
        # An FMI 3.0 FMU logs only with loggingOn and only in the enabled categories: the
        # status categories the FMU declares (the reasons quoted in the errors, as FMI 2.0's
        # are), every category with `logging`.
        status = [c.name for c in md.logCategories if c.name in STATUS_CATEGORIES]
        try:
            if me:
                self.slave.instantiate(loggingOn=logging or bool(status), logMessage=self._log3)
            else:
                self.slave.instantiate(loggingOn=logging or bool(status), eventModeUsed=self.event_mode_used,
                                       logMessage=self._log3)
        except Exception:
            log = "; ".join(self.messages) or "no message logged"
            call = "fmi3InstantiateModelExchange" if me else "fmi3InstantiateCoSimulation"
            raise FmuCallError(f"{instance_name}: {call} returned NULL: {log}") from None
        self.dll = self.slave.dll
        self.c = self.slave.component
        if status and not logging:
            names = (ctypes.c_char_p * len(status))(*(n.encode() for n in status))
            self.check(self.dll.fmi3SetDebugLogging(self.c, True, len(status), names),
                       "fmi3SetDebugLogging", status)
        self.state = "instantiated"
        self._start, self._stop = 0.0, None

    def check(self, status: int, call: str, names: Sequence[str] = ()):
        if status > 2:
            # fmi3Error and fmi3Fatal leave the instance in Terminated (or unusable, `2_3:24`):
            # `close` then only frees it.
            self.state = "terminated"
        super().check(status, call, names)

    def _log3(self, env, status, category, message):
        self.messages.append(f"[{STATUS[status] if 0 <= status < 6 else status}] {message.decode(errors='replace')}")

    def _typed(self, name: str):
        v = self.var(name)
        if v.type not in _FMI3_TYPES:
            raise TypeError(f"{self.name}: '{name}' is a {v.type} variable")
        return v, *_FMI3_TYPES[v.type]

    # --- name-based access -----------------------------------------------------------------
    def set(self, name: str, value) -> None:
        v, suffix, ctype = self._typed(name)
        vr = (ctypes.c_uint * 1)(v.valueReference)
        value = float(value) if suffix == "Float64" else int(value) if suffix == "Int32" else bool(value)
        call = f"fmi3Set{suffix}"
        self.check(getattr(self.dll, call)(self.c, vr, 1, (ctype * 1)(value), 1), call, [name])

    def get(self, name: str):
        v, suffix, ctype = self._typed(name)
        vr, arr = (ctypes.c_uint * 1)(v.valueReference), (ctype * 1)()
        call = f"fmi3Get{suffix}"
        self.check(getattr(self.dll, call)(self.c, vr, 1, arr, 1), call, [name])
        return arr[0]

    # --- preallocated calls (the hot path) -----------------------------------------------------
    def real_getter(self, names: Sequence[str]) -> Callable[[], ctypes.Array]:
        vrs = [self.var(n).valueReference for n in names]
        n = len(vrs)
        vr, out = (ctypes.c_uint * n)(*vrs), (ctypes.c_double * n)()
        f, c, check = self.dll.fmi3GetFloat64, self.c, self.check

        def get():
            status = f(c, vr, n, out, n)
            if status > 1:
                check(status, "fmi3GetFloat64", names)
            return out

        return get

    def real_setter(self, names: Sequence[str]) -> Callable[[Sequence[float]], None]:
        vrs = [self.var(n).valueReference for n in names]
        n = len(vrs)
        vr = (ctypes.c_uint * n)(*vrs)
        f, c, check = self.dll.fmi3SetFloat64, self.c, self.check

        def set_(values):
            status = f(c, vr, n, values, n)
            if status > 1:
                check(status, "fmi3SetFloat64", names)

        return set_

    def derivative_getter(self, name: str, orders: Sequence[int]) -> Callable[[], ctypes.Array]:
        vrs = [self.var(name).valueReference] * len(orders)
        n = len(vrs)
        vr, order, out = (ctypes.c_uint * n)(*vrs), (ctypes.c_int32 * n)(*orders), (ctypes.c_double * n)()
        f, c, check = self.dll.fmi3GetOutputDerivatives, self.c, self.check

        def get():
            status = f(c, vr, n, order, out, n)
            if status > 1:
                check(status, "fmi3GetOutputDerivatives", [name])
            return out

        return get

    def derivative_setter(self, name: str, orders: Sequence[int]):
        raise ValueError(f"{self.name}: FMI 3.0 has no fmi3SetInputDerivatives, so the derivatives of "
                         f"'{name}' cannot be forwarded: use a held coupling (\"held\" or \"jacobi\")")

    def integer_setter(self, name: str) -> Callable[[int], None]:
        v, suffix, _ = self._typed(name)
        if suffix != "Int32":
            raise TypeError(f"{self.name}: '{name}' is a {v.type} variable, not Int32")
        vr, val = (ctypes.c_uint * 1)(v.valueReference), (ctypes.c_int32 * 1)()
        f, c, check = self.dll.fmi3SetInt32, self.c, self.check

        def set_(value: int):
            val[0] = value
            status = f(c, vr, 1, val, 1)
            if status > 1:
                check(status, "fmi3SetInt32", [name])

        return set_

    def stepper(self) -> Callable[[float, float], None]:
        f, c, check = self.dll.fmi3DoStep, self.c, self.check
        event, terminate, early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        last = ctypes.c_double()
        p_event, p_terminate, p_early, p_last = map(ctypes.pointer, (event, terminate, early, last))
        after = self._after_step

        def step(tc: float, h: float):
            # noSetFMUStatePriorToCurrentPoint: this master never restores an earlier state.
            status = f(c, tc, h, True, p_event, p_terminate, p_early, p_last)
            if status > 1:
                check(status, f"fmi3DoStep(t = {tc:.9g}, h = {h:g})")
            if event.value or terminate.value or early.value:
                after(tc, h, event.value, terminate.value, early.value, last.value)

        return step

    def _after_step(self, tc: float, h: float, event: bool, terminate: bool, early: bool, last: float) -> None:
        """What fmi3DoStep asked for beyond the step: termination and an early return (this
        master did not allow one) end the run; an event is handled in Event Mode (`4_2:154`)."""
        call = f"fmi3DoStep(t = {tc:.9g}, h = {h:g})"
        log = "; ".join(self.messages) or "no message logged"
        if terminate:
            raise FmuCallError(f"{self.name}: {call} set terminateSimulation: {log}")
        if early:
            raise FmuCallError(f"{self.name}: {call} returned early at t = {last:.9g} although "
                               f"earlyReturnAllowed = false: {log}")
        if not self.event_mode_used:
            raise FmuCallError(f"{self.name}: {call} set eventHandlingNeeded although eventModeUsed = false: {log}")
        self.check(self.dll.fmi3EnterEventMode(self.c), "fmi3EnterEventMode")
        self._update_discrete_states()
        self.check(self.dll.fmi3EnterStepMode(self.c), "fmi3EnterStepMode")

    def clock_event(self, name: str) -> Callable[[], None]:
        """An event at the current communication point, in Step Mode after fmi3DoStep: Event
        Mode, the input clock `name` activated (fmi3SetClock), the discrete states updated,
        Step Mode again (`4_2:154`, `2_3:575`, `2_3:625`)."""
        v = self.var(name)
        if v.type != "Clock" or v.causality != "input":
            raise TypeError(f"{self.name}: '{name}' is a {v.causality} {v.type} variable, not an input clock")
        vr, active = (ctypes.c_uint * 1)(v.valueReference), (ctypes.c_bool * 1)(True)
        dll, c, check, update = self.dll, self.c, self.check, self._update_discrete_states

        def event():
            check(dll.fmi3EnterEventMode(c), "fmi3EnterEventMode")
            check(dll.fmi3SetClock(c, vr, 1, active), "fmi3SetClock", [name])
            update()
            check(dll.fmi3EnterStepMode(c), "fmi3EnterStepMode")

        return event

    def clock_event_with(self, name: str, real_names: Sequence[str]) -> Callable[[Sequence[float] | None], None]:
        """As `clock_event`, with the Float64 inputs `real_names` set in the Event Mode before
        the clock (fmi3SetFloat64 is allowed there for inputs, `2_3:555`; the event is evaluated
        with them): `event(values)`, or `event(None)` to keep the inputs as they are."""
        v = self.var(name)
        if v.type != "Clock" or v.causality != "input":
            raise TypeError(f"{self.name}: '{name}' is a {v.causality} {v.type} variable, not an input clock")
        vr, active = (ctypes.c_uint * 1)(v.valueReference), (ctypes.c_bool * 1)(True)
        set_real = self.real_setter(real_names)
        dll, c, check, update = self.dll, self.c, self.check, self._update_discrete_states

        def event(values=None):
            check(dll.fmi3EnterEventMode(c), "fmi3EnterEventMode")
            if values is not None:
                set_real(values)
            check(dll.fmi3SetClock(c, vr, 1, active), "fmi3SetClock", [name])
            update()
            check(dll.fmi3EnterStepMode(c), "fmi3EnterStepMode")

        return event

    def ticker(self, name: str) -> Callable[[float, float], bool]:
        """fmi3DoStep of an FMU with the output clock `name`: True when the step ticked it.
        A step that returns eventHandlingNeeded is followed by Event Mode, where fmi3GetClock
        reads the clock (`2_2_common_mechanisms.adoc:770`), fmi3UpdateDiscreteStates (which
        deactivates it, `2_3:575`) and fmi3EnterStepMode (`4_2:148`)."""
        v = self.var(name)
        if v.type != "Clock" or v.causality != "output":
            raise TypeError(f"{self.name}: '{name}' is a {v.causality} {v.type} variable, not an output clock")
        if not self.event_mode_used:
            raise ValueError(f"{self.name}: the output clock '{name}' needs Event Mode (eventModeUsed)")
        vr, active = (ctypes.c_uint * 1)(v.valueReference), (ctypes.c_bool * 1)()
        f, dll, c, check, update = self.dll.fmi3DoStep, self.dll, self.c, self.check, self._update_discrete_states
        event, terminate, early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        last = ctypes.c_double()
        p_event, p_terminate, p_early, p_last = map(ctypes.pointer, (event, terminate, early, last))

        def step(tc: float, h: float) -> bool:
            status = f(c, tc, h, True, p_event, p_terminate, p_early, p_last)
            if status > 1:
                check(status, f"fmi3DoStep(t = {tc:.9g}, h = {h:g})")
            if terminate.value or early.value:
                self._after_step(tc, h, event.value, terminate.value, early.value, last.value)
            if not event.value:
                return False
            check(dll.fmi3EnterEventMode(c), "fmi3EnterEventMode")
            check(dll.fmi3GetClock(c, vr, 1, active), "fmi3GetClock", [name])
            ticked = bool(active[0])
            update()
            check(dll.fmi3EnterStepMode(c), "fmi3EnterStepMode")
            return ticked

        return step

    def _update_discrete_states(self) -> None:
        """fmi3UpdateDiscreteStates until no discrete state needs an update (Event Mode)."""
        flags = [ctypes.c_bool() for _ in range(5)]
        next_time = ctypes.c_double()
        for _ in range(100):
            self.check(self.dll.fmi3UpdateDiscreteStates(self.c, *map(ctypes.byref, flags), ctypes.byref(next_time)),
                       "fmi3UpdateDiscreteStates")
            need_update, terminate = flags[0].value, flags[1].value
            if terminate:
                raise FmuCallError(f"{self.name}: fmi3UpdateDiscreteStates set terminateSimulation: "
                                   + ("; ".join(self.messages) or "no message logged"))
            if not need_update:
                return
        raise FmuCallError(f"{self.name}: fmi3UpdateDiscreteStates still needs an update after 100 iterations")

    # --- life cycle ----------------------------------------------------------------------------
    def setup(self, start: float, stop: float | None) -> None:
        """FMI 3.0 has no fmi3SetupExperiment: start and stop go to fmi3EnterInitializationMode."""
        if self.state != "instantiated":
            raise ValueError(f"{self.name}: setup after instantiation only (state {self.state})")
        self._start, self._stop = float(start), stop

    def enter_init(self) -> None:
        stop = self._stop
        self.check(self.dll.fmi3EnterInitializationMode(self.c, False, 0.0, self._start, stop is not None,
                                                       0.0 if stop is None else float(stop)),
                   "fmi3EnterInitializationMode")
        self.state = "initializationMode"

    def exit_init(self) -> None:
        self.check(self.dll.fmi3ExitInitializationMode(self.c), "fmi3ExitInitializationMode")
        if self.interface == "me":
            # Event Mode: em_mes.me_loop runs the initial event iteration (as for FMI 2.0).
            self.state = "eventMode"
            return
        if self.event_mode_used:
            # In Event Mode now (`4_2`, eventModeUsed): the initial event, then Step Mode.
            self._update_discrete_states()
            self.check(self.dll.fmi3EnterStepMode(self.c), "fmi3EnterStepMode")
        self.state = "stepMode"

    def close(self) -> None:
        try:
            if self.state == "stepMode" or (self.interface == "me" and self.state == "eventMode"):
                # (Model Exchange: Event or Continuous-Time Mode, which em_mes.me_loop tracks.)
                self.dll.fmi3Terminate(self.c)
        finally:
            self.slave.freeInstance()


def open_fmu(path, instance_name: str, strict: bool = False, logging: bool = False, interface: str = "cs") -> Fmu:
    """An `Fmu` or an `Fmu3`, as the modelDescription's fmiVersion says."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: build the FMUs with `bash tools/setup.sh`")
    version = read_model_description(str(path)).fmiVersion
    kind = Fmu3 if version.startswith("3.") else Fmu
    return kind(path, instance_name, strict=strict, logging=logging, interface=interface)
