"""The fmpy master: the actuator plant and the learning controller in the loop of
`em_mes.loop`, a scenario file in, trace.csv, cycles.csv and run.json out.

    from em_mes.master import run
    from em_mes.scenario import Scenario
    result = run(Scenario.load("scenarios/paper.json"), out_dir="results/paper")

    em-mes run scenarios/paper.json --cycles 5 [--strict] [--step-size H] [--fmus DIR] [--out DIR]
    em-mes run scenarios/paper.json --fmi 3 --coupling held

The run's files go to --out, by default to ./<scenario name>/ in the directory the command
runs in.

`--fmi 3` (`run(..., fmi=3)`) runs the FMI 3.0 Co-Simulation FMUs (dist/fmi3/) through the same
loop; FMI 3.0 has no fmi3SetInputDerivatives, so it needs a held coupling (`--coupling held` or
`jacobi`, or the scenario's `coupling`), and run.json records `"fmi": 3` (an FMI 2.0 run's
run.json has no `fmi` key: its fields stay those the native master also writes).
`--fmi 3 --interface me` runs the FMI 3.0 FMUs as Model Exchange through em_mes.me_loop, the
loop of FMI 2.0 Model Exchange with the FMI 3.0 calls (no coupling is used there, none refused).

In strict mode every call first goes through an independent model of the FMI 2.0 state
machine that raises StrictViolation on any call the standard does not allow; the tests run in
strict mode. Errors name the FMU, the call, the variable and quote the FMU's logged reason.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from fmpy import read_model_description

from . import paths
from .args import Parser, positive_float, positive_int
from .fmu import Fmu, FmuCallError, StrictViolation, open_fmu
from .loop import COUPLINGS, CYCLE_COLUMNS, TRACE_COLUMNS, CycleRow, Loop, Recorder
from .scenario import Scenario, check_parameters

__all__ = ["Result", "run", "write", "read_cycles", "read_trace", "Fmu", "FmuCallError", "StrictViolation", "Scenario"]


@dataclass
class Result:
    scenario: Scenario
    cycles: list[CycleRow]
    #: column -> values (TRACE_COLUMNS)
    trace: dict[str, list]
    timing: dict
    strict_calls: dict | None = None

    def q(self) -> list[float]:
        return [c.Q for c in self.cycles]


def _progress(total: int, enabled: bool, desc: str):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is an optional dependency (the `figures` extra)
        return None
    return tqdm(total=total, desc=desc, unit="cycle")


def _progress_of(rec, total: int, enabled: bool, desc: str):
    """A progress bar over cycles that `rec` advances with each cycle's Q and K1 (None if off)."""
    bar = _progress(total, enabled, desc)
    if bar is not None:
        def show(row: CycleRow) -> None:
            bar.set_postfix(Q=f"{row.Q:.4g}", K1=f"{row.K1:.4g}")
            bar.update(1)

        rec.on_cycle = show
    return bar


def run(scenario: Scenario, plant_fmu=None, controller_fmu=None, strict: bool = False, progress: bool = True,
        out_dir=None, interface: str = "cs", rtol: float | None = None, fmi: int = 2,
        plant_clock: bool = False, clocks: bool = False, counter_fmu=None) -> Result:
    """Run the scenario; write trace.csv, cycles.csv and run.json to out_dir if given. The FMUs
    default to those of `em_mes.paths` (for fmi=3, dist/fmi3/). interface "me": both FMUs as
    Model Exchange in em_mes.me_loop (scipy DOP853 at `rtol`, default 1e-11; the scenario's
    step_size only sets the trace's sampling, record_every*step_size seconds). fmi=3: the FMI 3.0
    FMUs through the same loops: Co-Simulation with a held coupling only (FMI 3.0 has no
    fmi3SetInputDerivatives), Model Exchange with any, and without strict mode (its checker is FMI 2.0's); plant_clock
    (FMI 3.0 only): the plant's cycle boundary through its input clock `cycle_reset` in Event
    Mode instead of its Int32 `cycle`; clocks (FMI 3.0 Co-Simulation only): the cycle counter FMU
    (`counter_fmu`, default dist/fmi3/cycle_counter.fmu) in the loop, its output clock
    `cycle_tick` raising the input clocks `cycle_reset` of the plant and the controller (their
    Int32 `cycle` unused; it includes plant_clock)."""
    check_fmi(fmi, scenario.coupling, strict, interface)
    if clocks and (fmi != 3 or interface != "cs"):
        raise ValueError("clocks: the cycle counter's output clock and the input clocks are FMI 3.0 Co-Simulation's "
                         "(fmi=3, interface='cs')")
    if plant_clock and fmi != 3:
        raise ValueError("plant_clock: the plant's clock cycle_reset is FMI 3.0's (fmi=3)")
    if plant_clock and interface == "me":
        raise ValueError("plant_clock is for the Co-Simulation loop: the Model Exchange loop passes the cycle "
                         "through the Int32 cycle of both FMUs")
    plant_fmu, controller_fmu = plant_fmu or paths.plant_fmu(fmi=fmi), controller_fmu or paths.controller_fmu(fmi=fmi)
    for f in (plant_fmu, controller_fmu):
        version = read_model_description(str(f)).fmiVersion if Path(f).exists() else None
        if version is not None and int(version.split(".")[0]) != fmi:
            raise ValueError(f"{f} is an FMI {version} FMU, but the run is FMI {fmi} (--fmi {version[0]})")
    plant = open_fmu(plant_fmu, "plant", strict=strict, interface=interface)
    try:
        controller = open_fmu(controller_fmu, "controller", strict=strict, interface=interface)
    except BaseException:
        plant.close()
        raise
    counter = None
    try:
        if clocks:
            counter_fmu = Path(counter_fmu) if counter_fmu else Path(plant_fmu).parent / f"{paths.COUNTER_ID}.fmu"
            counter = open_fmu(counter_fmu, "counter")
            if counter.fmi != 3:
                raise ValueError(f"{counter_fmu} is an FMI {counter.fmi} FMU, but the run is FMI 3 (--fmi 3)")
        if interface == "me":
            return _run_me(scenario, plant, controller, progress, out_dir, rtol)
        return _run(scenario, plant, controller, progress, out_dir, plant_clock, counter)
    finally:
        plant.close()
        controller.close()
        if counter is not None:
            counter.close()


#: run.json's timing.plant_cycle on the clock path (the native master writes the same).
PLANT_CYCLE_CLOCKS = "clocks cycle_tick -> cycle_reset"


def check_fmi(fmi: int, coupling: str, strict: bool = False, interface: str = "cs") -> None:
    """What an FMI 3.0 run cannot do, refused before anything is loaded (a ValueError saying why)."""
    if fmi not in (2, 3):
        raise ValueError(f"FMI version {fmi!r} is not 2 or 3")
    if fmi == 3:
        # Model Exchange passes u continuously: no coupling is used, none is refused.
        if coupling == "derivatives" and interface == "cs":
            raise ValueError('coupling "derivatives" needs fmi2SetRealInputDerivatives, which FMI 3.0 does not '
                             'have (no fmi3SetInputDerivatives): with FMI 3.0 use coupling "held" (plant first, '
                             'u held) or "jacobi" (--coupling held)')
        if strict:
            raise ValueError("strict mode checks the FMI 2.0 state machine: it does not apply to FMI 3.0")
        if interface not in ("cs", "me"):
            raise ValueError(f"interface {interface!r} is not 'cs' or 'me'")


def check(scenario: Scenario, plant_fmu=None, controller_fmu=None) -> None:
    """The names and values in the scenario's `plant` and `controller` against the FMUs'
    variables (a ScenarioError naming the file and the key, with the nearest name)."""
    plant_fmu, controller_fmu = plant_fmu or paths.plant_fmu(), controller_fmu or paths.controller_fmu()
    for f in (plant_fmu, controller_fmu):
        if not Path(f).exists():
            raise FileNotFoundError(f"{f} does not exist: build the FMUs with `bash tools/setup.sh` or pass --fmus DIR")
    check_parameters(scenario, read_model_description(str(plant_fmu)), read_model_description(str(controller_fmu)))


def _run(scenario: Scenario, plant: Fmu, controller: Fmu, progress: bool, out_dir, plant_clock: bool = False,
         counter: Fmu | None = None) -> Result:
    t_wall = time.perf_counter()
    check_parameters(scenario, plant.md, controller.md)
    loop = Loop.initialize(plant, controller, scenario.plant, scenario.controller, float(scenario.step_size),
                           coupling=scenario.coupling, plant_clock=plant_clock, counter=counter)
    rec = Recorder(loop, scenario.record_every, scenario.record_cycles)
    bar = _progress_of(rec, scenario.cycles, progress, scenario.name)
    t_loop = time.perf_counter()
    try:
        loop.run_cycles(scenario.cycles, (rec,))
    finally:
        if bar is not None:
            bar.close()
    loop_s = time.perf_counter() - t_loop
    n_steps = scenario.cycles * loop.steps
    timing = {
        "macro_steps": n_steps,
        "loop_seconds": loop_s,
        "us_per_macro_step": 1e6 * loop_s / n_steps,
        "seconds_per_cycle": loop_s / scenario.cycles,
        "total_seconds": time.perf_counter() - t_wall,
        "strict": plant.checker is not None,
    }
    if plant.fmi == 3:
        # (Only for FMI 3.0: an FMI 2.0 run's run.json keeps the fields the native master writes.)
        timing.update(fmi=3, plant_cycle=PLANT_CYCLE_CLOCKS if counter is not None
                      else "clock cycle_reset" if plant_clock else "Int32 cycle")
    strict_calls = None
    if plant.checker is not None:
        strict_calls = {"plant": dict(plant.checker.calls), "controller": dict(controller.checker.calls)}
    result = Result(scenario, rec.cycles, rec.trace, timing, strict_calls)
    if out_dir is not None:
        write(result, out_dir, plant, controller)
    return result


def _run_me(scenario: Scenario, plant: Fmu, controller: Fmu, progress: bool, out_dir, rtol) -> Result:
    from . import me_loop

    t_wall = time.perf_counter()
    check_parameters(scenario, plant.md, controller.md)
    rtol = me_loop.RTOL if rtol is None else float(rtol)
    loop = me_loop.MeLoop.initialize(plant, controller, scenario.plant, scenario.controller, rtol=rtol,
                                     atol=rtol * 1e-3)
    record_dt = scenario.record_every * float(scenario.step_size) if scenario.record_every else None
    rec = loop.recorder = me_loop.MeRecorder(controller, record_dt, scenario.record_cycles)
    bar = _progress_of(rec, scenario.cycles, progress, scenario.name + " (ME)")
    t_loop = time.perf_counter()
    try:
        loop.run_cycles(scenario.cycles)
    finally:
        if bar is not None:
            bar.close()
    loop_s = time.perf_counter() - t_loop
    steps = max(loop.stats["accepted_steps"], 1)
    timing = {
        "interface": "ModelExchange",
        "solver": {"method": "scipy DOP853", "rtol": rtol, "atol": rtol * 1e-3, "max_step": loop.max_step},
        "stats": loop.stats,
        "macro_steps": loop.stats["accepted_steps"],
        "loop_seconds": loop_s,
        "us_per_macro_step": 1e6 * loop_s / steps,
        "seconds_per_cycle": loop_s / scenario.cycles,
        "total_seconds": time.perf_counter() - t_wall,
        "strict": False,
    }
    if plant.fmi == 3:
        timing.update(fmi=3)
    result = Result(scenario, rec.cycles, rec.trace, timing, None)
    if out_dir is not None:
        write(result, out_dir, plant, controller)
    return result


def _relative(path: Path) -> str:
    root = paths.ROOT
    path = Path(path).resolve()
    if root is not None:
        try:
            return str(path.relative_to(root))
        except ValueError:
            pass
    return str(path)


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
            f.write(",".join(repr(int(v) if isinstance(v, bool) else v) for v in asdict(c).values()) + "\n")
    fmi3 = result.timing.get("fmi") == 3
    info = {
        "scenario": asdict(result.scenario),
        "interface": result.timing.get("interface", "CoSimulation"),
        "timing": result.timing,
        "fmus": {
            fmu.name: {"path": _relative(fmu.path), "guid": fmu.md.guid, "generationTool": fmu.md.generationTool,
                       **({"fmiVersion": fmu.md.fmiVersion} if fmi3 else {})}
            for fmu in (plant, controller)
            if fmu is not None
        },
    }
    if fmi3:
        # An FMI 2.0 run's run.json has exactly the fields the native master writes
        # (tests/test_native_master.py); "fmi" is there only for FMI 3.0.
        info = {"fmi": 3, **info}
    (out / "run.json").write_text(json.dumps(info, indent=2) + "\n")


def read_cycles(path) -> list[dict[str, float]]:
    """cycles.csv (or the reference's) back as a list of dicts of floats."""
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    return [dict(zip(header, map(float, line.split(",")))) for line in lines[1:]]


def read_trace(path) -> dict[str, list[float]]:
    lines = Path(path).read_text().splitlines()
    header = lines[0].split(",")
    cols: dict[str, list[float]] = {h: [] for h in header}
    for line in lines[1:]:
        for h, v in zip(header, line.split(",")):
            cols[h].append(float(v))
    return cols


def add_fmu_arguments(ap: argparse.ArgumentParser) -> None:
    """--fmus DIR, --plant FMU, --controller FMU."""
    ap.add_argument("--fmus", default=None, help="directory with em_actuator.fmu and mes_controller.fmu")
    ap.add_argument("--plant", default=None, help="the plant FMU (default: FMUS/em_actuator.fmu)")
    ap.add_argument("--controller", default=None, help="the controller FMU (default: FMUS/mes_controller.fmu)")


def fmus_of(args, fmi: int = 2) -> tuple[Path, Path]:
    return (Path(args.plant) if args.plant else paths.plant_fmu(args.fmus, fmi),
            Path(args.controller) if args.controller else paths.controller_fmu(args.fmus, fmi))


def main(argv=None) -> int:
    ap = Parser(prog="em-mes run", description="One run of a scenario through the fmpy master.")
    ap.add_argument("scenario", help="scenario JSON file (format: em_mes/scenario.schema.json)")
    ap.add_argument("--out", default=None, help="output directory (default ./<scenario name>)")
    ap.add_argument("--strict", action="store_true", help="check every call against the FMI 2.0 state machine")
    ap.add_argument("--cycles", type=positive_int, default=None, help="override the number of cycles")
    ap.add_argument("--step-size", type=positive_float, default=None, help="override the communication step [s]")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--interface", choices=("cs", "me"), default="cs",
                    help="cs: Co-Simulation (default); me: Model Exchange, both FMUs' states integrated by scipy's "
                         "DOP853, the cycle end a time event (the step size then only sets the trace's sampling)")
    ap.add_argument("--rtol", type=positive_float, default=None, help="Model Exchange: the solver's rtol (1e-11)")
    ap.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                    help="2: the FMI 2.0 FMUs (default, dist/); 3: the FMI 3.0 FMUs (dist/fmi3/): Co-Simulation with "
                         "the held couplings only, or Model Exchange with --interface me")
    ap.add_argument("--coupling", choices=sorted(COUPLINGS), default=None,
                    help="override the scenario's coupling (FMI 3.0: held or jacobi)")
    ap.add_argument("--plant-clock", action="store_true",
                    help="--fmi 3: the plant's cycle boundary through its input clock cycle_reset (Event Mode) "
                         "instead of its Int32 cycle")
    ap.add_argument("--clocks", action="store_true",
                    help="--fmi 3: the cycle boundary through clocks: the cycle counter FMU (FMUS/cycle_counter.fmu, "
                         "or --counter) in the loop, its output clock cycle_tick raising the input clocks cycle_reset "
                         "of the plant and the controller (extends --plant-clock, which keeps the controller's Int32 "
                         "cycle)")
    ap.add_argument("--counter", default=None, help="--clocks: the counter FMU (default: FMUS/cycle_counter.fmu)")
    add_fmu_arguments(ap)
    args = ap.parse_args(argv)
    if args.clocks and (args.fmi != 3 or args.interface != "cs"):
        ap.error("--clocks: the clocks are FMI 3.0 Co-Simulation's: it needs --fmi 3 (and --interface cs)")
    if args.counter and not args.clocks:
        ap.error("--counter is the clock path's counter FMU: it needs --clocks")
    if args.strict and args.interface == "me":
        ap.error("--strict checks the Co-Simulation state machine; it does not apply to --interface me")
    if args.rtol is not None and args.interface != "me":
        ap.error("--rtol is the Model Exchange solver's: it needs --interface me")
    if args.plant_clock and args.interface == "me":
        ap.error("--plant-clock is for Co-Simulation: the Model Exchange loop passes the cycle through the Int32 cycle")
    if args.plant_clock and args.fmi != 3:
        ap.error("--plant-clock: the plant's clock cycle_reset is FMI 3.0's: it needs --fmi 3")
    if args.fmi == 3 and args.strict:
        ap.error("--strict checks the FMI 2.0 state machine; it does not apply to --fmi 3")
    sc = Scenario.load(args.scenario)
    if args.cycles is not None:
        sc = sc.with_(cycles=args.cycles)
    if args.step_size is not None:
        sc = sc.with_(step_size=args.step_size)
    if args.coupling is not None:
        sc = sc.with_(coupling=args.coupling)
    try:
        check_fmi(args.fmi, sc.coupling, interface=args.interface)
    except ValueError as e:
        ap.error(f"{args.scenario}: {e}")
    plant_fmu, controller_fmu = fmus_of(args, args.fmi)
    res = run(sc, plant_fmu, controller_fmu, strict=args.strict, progress=not args.quiet,
              out_dir=args.out or paths.results_dir() / sc.name, interface=args.interface, rtol=args.rtol,
              fmi=args.fmi, plant_clock=args.plant_clock, clocks=args.clocks,
              counter_fmu=args.counter or (paths.counter_fmu(args.fmus, 3) if args.clocks else None))
    print(json.dumps(res.timing, indent=2))
    for c in res.cycles[-3:]:
        print(f"cycle {c.cycle}: Q = {c.Q:.6g}, K = ({c.K1:.5g}, {c.K2:.5g}, {c.K3:.5g}, {c.k:.4g})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
