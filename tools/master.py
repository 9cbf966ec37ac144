"""The fmpy master: the actuator plant and the learning controller in one Gauss-Seidel loop.

    from master import Scenario, run
    result = run(Scenario.load("scenarios/paper.json"), out_dir="results/paper")

At every communication point t_k = k*h the loop runs, in this order (FMI 2.0 Co-Simulation,
no call outside the state machine):

    [event step only] plant.cycle = controller.cycle = I   (the step that ends at I*t_f)
    plant.doStep(t_k, h)
    x, v, acc, i = plant outputs at t_k + h
    controller.setReal(x, v, acc, i); controller.doStep(t_k, h)
    u, u', u'' = controller output and its derivatives at t_k + h
    plant.setReal(u); plant.setRealInputDerivatives(u', u'')

The plant integrates the event step and then applies its reset, so the controller's first
voltage of the new cycle is computed from the reset state (no step of stale control). Initial
values are exchanged in Initialization Mode, where interleaving set and get is legal.

The inner loop calls the FMUs' C functions through fmpy's ctypes bindings with preallocated
arrays (3-4x faster than FMU2Slave's convenience methods). In strict mode every call first goes
through a model of the FMI 2.0 state machine that raises StrictViolation on any call the
standard does not allow; the tests run in strict mode.
"""

from __future__ import annotations

import collections
import ctypes
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

ROOT = Path(__file__).resolve().parent.parent
PLANT_FMU = ROOT / "dist" / "em_actuator.fmu"
CONTROLLER_FMU = ROOT / "dist" / "mes_controller.fmu"

MEASURED = ("x", "v", "acc", "i")
TRACE_COLUMNS = ("t", "cycle", "x", "v", "acc", "i", "u", "x_ref", "v_ref", "a_ref", "z1", "z2", "z3")
CONTROLLER_TRACE = ("u", "x_ref", "v_ref", "a_ref", "z1", "z2", "z3")
CYCLE_REALS = ("K1", "K2", "K3", "k", "K1_candidate", "K2_candidate", "K3_candidate", "k_candidate", "Q", "Q_first")
CYCLE_COLUMNS = (
    "cycle", "K1", "K2", "K3", "k", "K1_candidate", "K2_candidate", "K3_candidate", "k_candidate",
    "gains_rejected", "Q", "z1_end", "z2_end", "z3_end", "x_end", "v_end",
)
STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


class FmuCallError(RuntimeError):
    """An FMU answered a call with a status above Warning."""


class StrictViolation(RuntimeError):
    """The master made a call that the FMI 2.0 state machine does not allow."""


@dataclass
class Scenario:
    """One run of the loop. The same JSON file drives the fmpy and the native master."""

    name: str = "default"
    description: str = ""
    step_size: float = 1e-5
    cycles: int = 1
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    # Record every `record_every` macro steps of the cycles listed in `record_cycles`
    # (1-based; empty list: every cycle). record_every = 0 records no trace.
    record_every: int = 10
    record_cycles: list = field(default_factory=list)

    @staticmethod
    def load(path) -> "Scenario":
        data = json.loads(Path(path).read_text())
        known = set(Scenario.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"{path}: unknown scenario keys {sorted(unknown)} (known: {sorted(known)})")
        return Scenario(**data)

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    def with_(self, **changes) -> "Scenario":
        data = asdict(self)
        for key, value in changes.items():
            if key in ("plant", "controller"):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return Scenario(**data)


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
    """One FMU instance with name-based access and fast preallocated C calls."""

    def __init__(self, path, instance_name: str, strict: bool = False, logging: bool = False):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path} does not exist: build it with `bash tools/setup.sh`")
        self.name = instance_name
        self.md = read_model_description(str(self.path))
        self.unzip = extract(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages = collections.deque(maxlen=20)
        self.checker = StateMachine(instance_name, self.md) if strict else None
        self.slave = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.unzip,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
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
    def real_getter(self, names: Sequence[str]):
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

    def real_setter(self, names: Sequence[str]):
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

    def derivative_getter(self, name: str, orders: Sequence[int]):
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

    def derivative_setter(self, name: str, orders: Sequence[int]):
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

    def integer_setter(self, name: str):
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

    def stepper(self):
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
            if self.checker is None or self.checker.state == "stepComplete":
                self.dll.fmi2Terminate(self.c)
        finally:
            self.slave.freeInstance()


@dataclass
class Result:
    scenario: Scenario
    cycles: list  # one dict per cycle (CYCLE_COLUMNS)
    trace: dict  # column -> list (TRACE_COLUMNS)
    timing: dict
    strict_calls: dict | None = None

    def q(self) -> list:
        return [c["Q"] for c in self.cycles]


def _progress(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in tools/requirements.txt
        return None
    return tqdm(total=total, desc=desc, unit="cycle")


def run(
    scenario: Scenario,
    plant_fmu=PLANT_FMU,
    controller_fmu=CONTROLLER_FMU,
    strict: bool = False,
    progress: bool = True,
    out_dir=None,
) -> Result:
    """Run the scenario; write trace.csv, cycles.csv and run.json to out_dir if given."""
    h = float(scenario.step_size)
    plant = Fmu(plant_fmu, "plant", strict=strict)
    controller = Fmu(controller_fmu, "controller", strict=strict)
    try:
        return _run(scenario, h, plant, controller, progress, out_dir)
    finally:
        plant.close()
        controller.close()


def _run(scenario: Scenario, h: float, plant: Fmu, controller: Fmu, progress: bool, out_dir) -> Result:
    t_wall = time.perf_counter()
    cycle_time = float(scenario.controller.get("cycle_time", controller.var("cycle_time").start))
    steps = round(cycle_time / h)
    if not math.isclose(steps * h, cycle_time, rel_tol=1e-9):
        raise ValueError(f"step_size {h} s does not divide cycle_time {cycle_time} s")
    for fmu, params in ((plant, scenario.plant), (controller, scenario.controller)):
        fmu.setup(0.0, None)
        fmu.set_parameters(params)
        fmu.enter_init()

    # Initialization Mode: plant outputs -> controller inputs -> controller u -> plant u.
    get_y = plant.real_getter(MEASURED)
    set_y = controller.real_setter(MEASURED)
    get_u = controller.real_getter(("u",))
    set_u = plant.real_setter(("u",))
    set_y(get_y())
    set_u(get_u())
    plant.exit_init()
    controller.exit_init()
    get_du = controller.derivative_getter("u", (1, 2))
    set_du = plant.derivative_setter("u", (1, 2))
    set_du(get_du())

    plant_step, controller_step = plant.stepper(), controller.stepper()
    set_plant_cycle, set_controller_cycle = plant.integer_setter("cycle"), controller.integer_setter("cycle")
    get_record = controller.real_getter(CONTROLLER_TRACE)
    get_cycle = controller.real_getter(CYCLE_REALS)
    get_z = controller.real_getter(("z1", "z2", "z3"))

    trace = {c: [] for c in TRACE_COLUMNS}
    cycles = []
    every = int(scenario.record_every)
    record_set = set(scenario.record_cycles)
    bar = _progress(scenario.cycles, progress, scenario.name)
    gains_now = dict(zip(CYCLE_REALS, get_cycle()))
    rejected_now = bool(controller.get("gains_rejected"))
    t_loop = time.perf_counter()
    k_total = 0
    try:
        for cycle in range(1, scenario.cycles + 1):
            record = every > 0 and (not record_set or cycle in record_set)
            z_end = y_end = None
            for k in range(steps):
                t = k_total * h
                if k == steps - 1:
                    # The step that ends at the cycle boundary carries the event.
                    set_plant_cycle(cycle)
                    set_controller_cycle(cycle)
                plant_step(t, h)
                y = get_y()
                set_y(y)
                controller_step(t, h)
                set_u(get_u())
                set_du(get_du())
                k_total += 1
                if k == steps - 2 or steps == 1:
                    # The last communication point before the reset: the cycle's end.
                    z_end, y_end = tuple(get_z()), tuple(y)
                if record and (k + 1) % every == 0 and k != steps - 1:
                    rec = get_record()
                    row = (t + h, cycle, y[0], y[1], y[2], y[3], *rec)
                    for col, value in zip(TRACE_COLUMNS, row):
                        trace[col].append(value)
            after = dict(zip(CYCLE_REALS, get_cycle()))
            cycles.append({
                "cycle": cycle,
                **{g: gains_now[g] for g in ("K1", "K2", "K3", "k", "K1_candidate", "K2_candidate", "K3_candidate", "k_candidate")},
                "gains_rejected": rejected_now,
                "Q": after["Q"],
                "z1_end": z_end[0], "z2_end": z_end[1], "z3_end": z_end[2],
                "x_end": y_end[0], "v_end": y_end[1],
            })
            gains_now, rejected_now = after, bool(controller.get("gains_rejected"))
            if bar is not None:
                bar.set_postfix(Q=f"{after['Q']:.4g}", K1=f"{gains_now['K1']:.4g}")
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    loop_s = time.perf_counter() - t_loop
    n_steps = scenario.cycles * steps
    timing = {
        "macro_steps": n_steps,
        "loop_seconds": loop_s,
        "us_per_macro_step": 1e6 * loop_s / n_steps,
        "seconds_per_cycle": loop_s / scenario.cycles,
        "total_seconds": time.perf_counter() - t_wall,
        "strict": plant.checker is not None,
    }
    strict_calls = None
    if plant.checker is not None:
        strict_calls = {"plant": dict(plant.checker.calls), "controller": dict(controller.checker.calls)}
    result = Result(scenario, cycles, trace, timing, strict_calls)
    if out_dir is not None:
        write(result, out_dir, plant, controller)
    return result


def write(result: Result, out_dir, plant: Fmu | None = None, controller: Fmu | None = None) -> None:
    """trace.csv, cycles.csv and run.json (the scenario, the FMUs and the timing)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "trace.csv", "w") as f:
        f.write(",".join(TRACE_COLUMNS) + "\n")
        cols = [result.trace[c] for c in TRACE_COLUMNS]
        for row in zip(*cols):
            f.write(",".join(repr(v) for v in row) + "\n")
    with open(out / "cycles.csv", "w") as f:
        f.write(",".join(CYCLE_COLUMNS) + "\n")
        for c in result.cycles:
            f.write(",".join(repr(int(c[k]) if k == "gains_rejected" else c[k]) for k in CYCLE_COLUMNS) + "\n")
    info = {
        "scenario": asdict(result.scenario),
        "timing": result.timing,
        "fmus": {
            fmu.name: {"path": os.path.relpath(fmu.path, ROOT), "guid": fmu.md.guid, "generationTool": fmu.md.generationTool}
            for fmu in (plant, controller)
            if fmu is not None
        },
    }
    (out / "run.json").write_text(json.dumps(info, indent=2) + "\n")


def read_cycles(path) -> list:
    """cycles.csv back as a list of dicts of floats."""
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    return [dict(zip(header, map(float, line.split(",")))) for line in lines[1:]]


def read_trace(path) -> dict:
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    cols = {h: [] for h in header}
    for line in lines[1:]:
        for h, v in zip(header, line.split(",")):
            cols[h].append(float(v))
    return cols


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", help="scenario JSON file")
    ap.add_argument("--out", default=None, help="output directory (default results/<scenario name>)")
    ap.add_argument("--strict", action="store_true", help="check every call against the FMI 2.0 state machine")
    ap.add_argument("--cycles", type=int, default=None, help="override the number of cycles")
    ap.add_argument("--step-size", type=float, default=None, help="override the communication step [s]")
    args = ap.parse_args()
    sc = Scenario.load(args.scenario)
    if args.cycles is not None:
        sc = sc.with_(cycles=args.cycles)
    if args.step_size is not None:
        sc = sc.with_(step_size=args.step_size)
    res = run(sc, strict=args.strict, out_dir=args.out or ROOT / "results" / sc.name)
    print(json.dumps(res.timing, indent=2))
    for c in res.cycles[-3:]:
        print(f"cycle {c['cycle']}: Q = {c['Q']:.6g}, K = ({c['K1']:.5g}, {c['K2']:.5g}, {c['K3']:.5g}, {c['k']:.4g})")
