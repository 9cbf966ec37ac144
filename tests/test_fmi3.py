"""The FMUs packaged as FMI 3.0 Co-Simulation (dist/fmi3/<id>.fmu) through fmpy: the archives
and their modelDescriptions (fmpy's validation with no message, the committed copies; for the
plant units on every Float64 and the clock); the plant under a voltage input compared with the
FMI 2.0 plant (dist/em_actuator.fmu) under the same input, through the Int32 `cycle` path and
through the clock `cycle_reset`; the counter and the controller against their FMI 2.0 FMUs under
the same inputs; and FMU states (a serialized state continues bit for bit in another instance;
a tampered one is refused with fmi3Error). Then the fmpy master on the FMI 3.0 FMUs (em-mes run
--fmi 3: the paper scenario gives the FMI 2.0 run's cycles.csv byte for byte with a held coupling,
through the Int32 `cycle` and through the plant's clock; its refusals and errors), the native
master on them (native-master run --fmi 3: the fmpy master's files byte for byte) and Ecos on
them (the counter and the controller). Model Exchange through FMI 3.0: the ModelExchange part of
the modelDescriptions (validated by fmpy with the rest), and the fmpy master's Model Exchange
loop (em-mes run --fmi 3 --interface me, fmpy's FMU3Model) against its FMI 2.0 run, byte for byte.
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import zipfile

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from conftest import FMU_PATHS, H, MODEL_IDS, PLANT_FMU, ROOT

FMU3_PATHS = {mid: ROOT / "dist" / "fmi3" / f"{mid}.fmu" for mid in MODEL_IDS}
PLANT3_FMU = FMU3_PATHS["em_actuator"]

#: The FMI 3.0 status fmi3Error (fmi3FunctionTypes.h).
FMI3_ERROR = 3


@pytest.fixture(scope="module")
def md3():
    if not PLANT3_FMU.exists():
        pytest.fail(f"{PLANT3_FMU} is missing: run `cargo run --release -p tools --bin fmu-pack -- build`")
    return read_model_description(str(PLANT3_FMU))


@pytest.fixture(scope="module")
def dir3(tmp_path_factory) -> str:
    return extract(str(PLANT3_FMU), unzipdir=str(tmp_path_factory.mktemp("plant3")))


@pytest.fixture(scope="module")
def dir2(tmp_path_factory) -> str:
    return extract(str(PLANT_FMU), unzipdir=str(tmp_path_factory.mktemp("plant2")))


@pytest.mark.parametrize("mid", MODEL_IDS)
def test_fmpy_validates_each_fmi3_fmu_with_no_message(mid):
    assert validate_fmu(str(FMU3_PATHS[mid])) == []


@pytest.mark.parametrize("mid", MODEL_IDS)
def test_each_archive_has_the_fmi3_layout_and_the_committed_model_description(mid):
    committed = ROOT / "modelDescription" / "fmi3" / mid / "modelDescription.xml"
    with zipfile.ZipFile(FMU3_PATHS[mid]) as z:
        names = set(z.namelist())
        assert names == {
            "modelDescription.xml",
            f"binaries/x86_64-linux/{mid}.so",
            "documentation/index.html",
        }
        assert z.read("modelDescription.xml") == committed.read_bytes(), (
            f"dist/fmi3/{mid}.fmu carries another modelDescription.xml than modelDescription/fmi3/{mid}/"
        )
        doc = z.read("documentation/index.html").decode()
        assert "FMI 3.0 Model Exchange and Co-Simulation" in doc and "<code>time</code>" in doc
        assert "<td>Real</td>" not in doc, "FMI 3.0 type names"
    md = read_model_description(str(FMU3_PATHS[mid]))
    assert md.fmiVersion == "3.0"
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type == "Float64":
            assert v.unit in units, f"{mid}: {v.name}: unit {v.unit!r} not declared"


def test_the_model_description_declares_units_clock_and_capabilities(md3):
    assert md3.fmiVersion == "3.0"
    cs = md3.coSimulation
    assert cs.modelIdentifier == "em_actuator"
    # (fmpy 0.3.32 keeps its FMI 2.0 attribute names for canGetAndSetFMUState and canSerializeFMUState.)
    assert cs.hasEventMode and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert not cs.providesIntermediateUpdate
    units = {u.name for u in md3.unitDefinitions}
    floats = [v for v in md3.modelVariables if v.type == "Float64"]
    assert len(floats) > 20
    for v in floats:
        assert v.unit in units, f"{v.name}: unit {v.unit!r} not declared"
    by_name = {v.name: v for v in md3.modelVariables}
    assert by_name["x"].unit == "m" and by_name["u"].unit == "V" and by_name["rtol"].unit == "1"
    clock = by_name["cycle_reset"]
    assert (clock.type, clock.causality, clock.intervalVariability) == ("Clock", "input", "triggered")
    assert by_name["time"].causality == "independent"
    assert md3.guid == md3.instantiationToken != read_model_description(str(PLANT_FMU)).guid
    outputs = {o.variable.name for o in md3.outputs}
    assert outputs == {"x", "v", "acc", "i", "magnetic_force", "resets"}


@pytest.mark.parametrize("mid", MODEL_IDS)
def test_the_model_exchange_part_is_fmi2s_model_exchange(mid):
    """Every FMU that FMI 2.0 offers as Model Exchange declares <ModelExchange> in FMI 3.0 too,
    with the same continuous states (ContinuousStateDerivative, whose `derivative` names the
    state) and event indicators (EventIndicator, each a local Float64 variable), which fmpy's
    validation (with the model structure: the states and derivatives among the initial
    unknowns) accepts with no message (test_fmpy_validates_each_fmi3_fmu_with_no_message)."""
    md2 = read_model_description(str(FMU_PATHS[mid]))
    md3 = read_model_description(str(FMU3_PATHS[mid]))
    assert md2.modelExchange is not None and md3.modelExchange is not None
    assert md3.modelExchange.modelIdentifier == mid
    assert [d.variable.name for d in md3.derivatives] == [d.variable.name for d in md2.derivatives]
    assert [d.variable.derivative.name for d in md3.derivatives] == [d.variable.derivative.name for d in md2.derivatives]
    assert md3.numberOfEventIndicators == md2.numberOfEventIndicators
    for k, e in enumerate(md3.eventIndicators):
        assert (e.variable.name, e.variable.causality, e.variable.type) == (f"event_indicator_{k}", "local", "Float64")
    initial = {u.variable.name for u in md3.initialUnknowns}
    for d in md3.derivatives:
        assert {d.variable.name, d.variable.derivative.name} <= initial


def voltage(k: int, i_start: float) -> float:
    """The holding voltage R·i_start plus a few volts, varying (moves the armature)."""
    return 6.0 * i_start + 3.0 * math.sin(0.7 * k)


class Run:
    """A plant run: x, v, i and resets after each step (floats as their bit patterns)."""

    def __init__(self):
        self.rows: list[tuple] = []

    def add(self, x, v, i, resets):
        bits = tuple(struct.unpack("<Q", struct.pack("<d", y))[0] for y in (x, v, i))
        self.rows.append((*bits, resets))


def vrs(md):
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    return by_name


def run_fmi2(dir2: str, steps: int, boundaries: set[int]) -> Run:
    md = read_model_description(dir2)
    vr = vrs(md)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=dir2, modelIdentifier="em_actuator", instanceName="p2")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    (i_start,) = fmu.getReal([vr["i_start"]])
    run, cycle, t = Run(), 0, 0.0
    for k in range(steps):
        fmu.setReal([vr["u"]], [voltage(k, i_start)])
        if k in boundaries:
            cycle += 1
            fmu.setInteger([vr["cycle"]], [cycle])
        fmu.doStep(t, H)
        t += H
        run.add(*fmu.getReal([vr["x"], vr["v"], vr["i"]]), fmu.getInteger([vr["resets"]])[0])
    fmu.terminate()
    fmu.freeInstance()
    return run


def started3(dir3: str, name: str = "p3") -> tuple[FMU3Slave, dict]:
    md = read_model_description(dir3)
    vr = vrs(md)
    fmu = FMU3Slave(
        guid=md.instantiationToken, unzipDirectory=dir3, modelIdentifier="em_actuator", instanceName=name
    )
    # The plant has a clock: eventModeUsed = true is required (2_3_common_states.adoc:90).
    fmu.instantiate(eventModeUsed=True)
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterStepMode()
    return fmu, vr


def run_fmi3(dir3: str, steps: int, boundaries: set[int], clock: bool) -> Run:
    """The FMI 3.0 plant: a boundary through the Int32 `cycle` (raised for the step that ends at
    it, as in FMI 2.0) or through the clock (Event Mode after that step)."""
    fmu, vr = started3(dir3)
    (i_start,) = fmu.getFloat64([vr["i_start"]])
    run, cycle, t = Run(), 0, 0.0
    for k in range(steps):
        fmu.setFloat64([vr["u"]], [voltage(k, i_start)])
        if k in boundaries and not clock:
            cycle += 1
            fmu.setInt32([vr["cycle"]], [cycle])
        event, terminate, early, last = fmu.doStep(t, H)
        assert (event, terminate, early, last) == (False, False, False, t + H)
        t += H
        if k in boundaries and clock:
            fmu.enterEventMode()
            fmu.setClock([vr["cycle_reset"]], [True])
            assert fmu.updateDiscreteStates()[0:2] == (False, False)
            fmu.enterStepMode()
        run.add(*fmu.getFloat64([vr["x"], vr["v"], vr["i"]]), fmu.getInt32([vr["resets"]])[0])
    assert fmu.getFloat64([vr["time"]]) == [t]
    fmu.terminate()
    fmu.freeInstance()
    return run


BOUNDARIES = {40, 90}
STEPS = 120


def test_the_fmi3_plant_under_a_voltage_is_the_fmi2_plant_bit_for_bit_int32_path(dir2, dir3):
    fmi2 = run_fmi2(dir2, STEPS, BOUNDARIES)
    fmi3 = run_fmi3(dir3, STEPS, BOUNDARIES, clock=False)
    assert fmi3.rows == fmi2.rows
    # The comparison can fail: the armature moved, and the resets happened.
    assert fmi2.rows[39][0] != fmi2.rows[0][0] and fmi2.rows[-1][3] == 2
    assert fmi3.rows != run_fmi2(dir2, STEPS, set()).rows


def test_the_clock_path_is_the_fmi2_cycle_path_bit_for_bit(dir2, dir3):
    fmi2 = run_fmi2(dir2, STEPS, BOUNDARIES)
    fmi3 = run_fmi3(dir3, STEPS, BOUNDARIES, clock=True)
    assert fmi3.rows == fmi2.rows


def test_a_serialized_state_continues_bit_for_bit_and_a_tampered_one_is_refused(dir3):
    fmu, vr = started3(dir3, "a")
    (i_start,) = fmu.getFloat64([vr["i_start"]])
    out = [vr["x"], vr["v"], vr["i"]]

    def steps(f, k0, n):
        rows = []
        for k in range(k0, k0 + n):
            f.setFloat64([vr["u"]], [voltage(k, i_start)])
            f.doStep(k * H, H)
            rows.append(f.getFloat64(out))
        return rows

    steps(fmu, 0, 30)
    state = fmu.getFMUState()
    data = fmu.serializeFMUState(state)
    fmu.freeFMUState(state)
    reference = steps(fmu, 30, 30)
    other, _ = started3(dir3, "b")
    restored = other.deserializeFMUState(data)
    other.setFMUState(restored)
    assert steps(other, 30, 30) == reference
    # A tampered state: the position changed, the model's state not: refused by name.
    doc = json.loads(bytes(data))
    doc["snapshot"]["values"]["real"][vr["x"]] = 0.123
    messages = []
    third = FMU3Slave(
        guid=read_model_description(dir3).instantiationToken,
        unzipDirectory=dir3,
        modelIdentifier="em_actuator",
        instanceName="c",
    )
    third.instantiate(
        eventModeUsed=True,
        loggingOn=True,
        logMessage=lambda env, status, category, message: messages.append(message.decode()),
    )
    with pytest.raises(FMICallException) as refused:
        third.deserializeFMUState(json.dumps(doc).encode())
    assert refused.value.status == FMI3_ERROR
    assert any("its value of 'x' is not what its model state gives" in m for m in messages), messages
    for f in (fmu, other, third):
        f.freeInstance()


def fmu2(mid: str, directory: str, name: str, params=None) -> tuple[FMU2Slave, dict]:
    md = read_model_description(directory)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory, modelIdentifier=mid, instanceName=name)
    fmu.instantiate()
    for k, x in (params or {}).items():
        fmu.setReal([vrs(md)[k]], [x])
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vrs(md)


def fmu3(mid: str, directory: str, name: str, params=None) -> tuple[FMU3Slave, dict]:
    """An FMI 3.0 instance in Step Mode (eventModeUsed: every FMU has a clock, 2_3:90)."""
    md = read_model_description(directory)
    fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=directory, modelIdentifier=mid, instanceName=name)
    fmu.instantiate(eventModeUsed=True)
    for k, x in (params or {}).items():
        fmu.setFloat64([vrs(md)[k]], [x])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterStepMode()
    return fmu, vrs(md)


def test_the_fmi3_counter_counts_as_the_fmi2_counter(tmp_path):
    mid = "cycle_counter"
    # A cycle of 5 ms (its parameter), so that the 3000 steps cross boundaries.
    params = {"cycle_time": 5e-3}
    a, vr = fmu2(mid, extract(str(FMU_PATHS[mid]), unzipdir=str(tmp_path / "2")), "c2", params)
    b, _ = fmu3(mid, extract(str(FMU3_PATHS[mid]), unzipdir=str(tmp_path / "3")), "c3", params)
    rows2, rows3, t = [], [], 0.0
    ticks = 0
    for _ in range(3000):
        a.doStep(t, H)
        if b.doStep(t, H)[0]:
            # eventHandlingNeeded: the output clock cycle_tick at a boundary.
            ticks += 1
            b.enterEventMode()
            b.updateDiscreteStates()
            b.enterStepMode()
        t += H
        rows2.append(a.getInteger([vr["cycle"]])[0])
        rows3.append(b.getInt32([vr["cycle"]])[0])
    assert rows3 == rows2
    assert rows2[-1] == 6, "the run crossed the boundaries of 30 ms / 5 ms"
    assert ticks == 6
    for f in (a, b):
        f.terminate()
        f.freeInstance()


def closed_loop(version: int, tmp_path, steps: int, boundary: int) -> list[list]:
    """The plant and the controller of one FMI version in a loop, plant first with u held
    (coupling 3): u to the plant, its step, its outputs to the controller, the controller's
    step; the Int32 `cycle` raised on both for the step that ends at `boundary`. The rows: the
    plant's x, the controller's u, z1 and iteration after each step."""
    pid, cid = "em_actuator", "mes_controller"
    paths = FMU_PATHS if version == 2 else FMU3_PATHS
    pdir = extract(str(paths[pid]), unzipdir=str(tmp_path / f"p{version}"))
    cdir = extract(str(paths[cid]), unzipdir=str(tmp_path / f"c{version}"))
    y_names = ("x", "v", "acc", "i")
    if version == 2:
        plant, pvr = fmu2(pid, pdir, "plant2")
        get, set_, set_int, get_int = "getReal", "setReal", "setInteger", "getInteger"
    else:
        plant, pvr = started3(pdir, "plant3")
        get, set_, set_int, get_int = "getFloat64", "setFloat64", "setInt32", "getInt32"
    y0 = getattr(plant, get)([pvr[n] for n in y_names])
    # The controller starts from the plant's initial outputs (its inputs set before
    # initialization).
    md = read_model_description(cdir)
    cvr = vrs(md)
    if version == 2:
        ctrl = FMU2Slave(guid=md.guid, unzipDirectory=cdir, modelIdentifier=cid, instanceName="ctrl2")
        ctrl.instantiate()
        ctrl.setReal([cvr[n] for n in y_names], y0)
        ctrl.setupExperiment(startTime=0.0)
    else:
        ctrl = FMU3Slave(guid=md.instantiationToken, unzipDirectory=cdir, modelIdentifier=cid, instanceName="ctrl3")
        ctrl.instantiate(eventModeUsed=True)
        ctrl.setFloat64([cvr[n] for n in y_names], y0)
    ctrl.enterInitializationMode(**({} if version == 2 else {"startTime": 0.0}))
    ctrl.exitInitializationMode()
    if version == 3:
        ctrl.updateDiscreteStates()
        ctrl.enterStepMode()
    rows, t = [], 0.0
    for k in range(steps):
        (u,) = getattr(ctrl, get)([cvr["u"]])
        getattr(plant, set_)([pvr["u"]], [u])
        if k == boundary:
            getattr(plant, set_int)([pvr["cycle"]], [1])
            getattr(ctrl, set_int)([cvr["cycle"]], [1])
        plant.doStep(t, H)
        y = getattr(plant, get)([pvr[n] for n in y_names])
        getattr(ctrl, set_)([cvr[n] for n in y_names], y)
        ctrl.doStep(t, H)
        t += H
        rows.append(
            [y[0]] + getattr(ctrl, get)([cvr["u"], cvr["z1"]]) + getattr(ctrl, get_int)([cvr["iteration"]])
        )
    for f in (plant, ctrl):
        f.terminate()
        f.freeInstance()
    return rows


def test_the_fmi3_plant_and_controller_in_a_loop_are_the_fmi2_loop_bit_for_bit(tmp_path):
    fmi2 = closed_loop(2, tmp_path, 3000, 1500)
    fmi3 = closed_loop(3, tmp_path, 3000, 1500)
    assert fmi3 == fmi2
    # The comparison can fail: the armature moved, the voltage varied, the cycle finished.
    assert len({r[0] for r in fmi2}) > 100 and len({r[1] for r in fmi2}) > 100
    assert fmi2[-1][3] == 1


# --- the fmpy master (em_mes) on FMI 3.0 ----------------------------------------------------------

PAPER_JSON = ROOT / "scenarios" / "paper.json"


def paper(**changes):
    from em_mes.scenario import Scenario

    return Scenario.load(PAPER_JSON).with_(**changes)


def cycles_csv_of(fmi: int, scenario, out, plant_clock: bool = False, clocks: bool = False) -> bytes:
    from em_mes import master

    res = master.run(scenario, progress=False, out_dir=out, fmi=fmi, plant_clock=plant_clock, clocks=clocks)
    assert len(res.cycles) == scenario.cycles
    return (out / "cycles.csv").read_bytes()


@pytest.fixture(scope="module")
def paper12(tmp_path_factory):
    """The paper scenario over 12 cycles with the coupling "held" through the fmpy master: FMI
    2.0 (fmi2/), FMI 3.0 through the Int32 cycle (fmi3/), through the plant's clock (clock/) and
    through the clocks of all three (clocks/: the counter's output clock raising the plant's and
    the controller's input clocks), each directory with cycles.csv, trace.csv and run.json.
    Returns (scenario, directory)."""
    tmp_path = tmp_path_factory.mktemp("paper12")
    sc = paper(coupling="held", cycles=12, record_cycles=[1, 12], record_every=20)
    cycles_csv_of(2, sc, tmp_path / "fmi2")
    cycles_csv_of(3, sc, tmp_path / "fmi3")
    cycles_csv_of(3, sc, tmp_path / "clock", plant_clock=True)
    cycles_csv_of(3, sc, tmp_path / "clocks", clocks=True)
    return sc, tmp_path


def test_the_paper_experiment_through_fmi3_gives_the_fmi2_cycles_csv_byte_for_byte(paper12, tmp_path):
    """Issue 21's target: scenarios/paper.json (learning, safeguard, amplitude schedule) with the
    coupling "held" through the FMI 3.0 FMUs and through the FMI 2.0 FMUs: the same cycles.csv
    and trace.csv, byte for byte (the 40-cycle run: docs/fmi3.md, Status)."""
    from em_mes import master

    sc, runs = paper12
    fmi2 = (runs / "fmi2" / "cycles.csv").read_bytes()
    fmi3 = (runs / "fmi3" / "cycles.csv").read_bytes()
    assert fmi3 == fmi2
    assert (runs / "fmi3" / "trace.csv").read_bytes() == (runs / "fmi2" / "trace.csv").read_bytes()
    # The plant's boundary through its clock cycle_reset (Event Mode) instead of its Int32 cycle.
    assert (runs / "clock" / "cycles.csv").read_bytes() == fmi2
    assert (runs / "clock" / "trace.csv").read_bytes() == (runs / "fmi2" / "trace.csv").read_bytes()
    assert json.loads((runs / "clock" / "run.json").read_text())["timing"]["plant_cycle"] == "clock cycle_reset"
    # The clock path: the counter's cycle_tick raises cycle_reset of the plant and the controller
    # (the controller's cycle end in its Event Mode), no Int32 cycle set.
    for f in ("cycles.csv", "trace.csv"):
        assert (runs / "clocks" / f).read_bytes() == (runs / "fmi2" / f).read_bytes(), f
    timing = json.loads((runs / "clocks" / "run.json").read_text())["timing"]
    assert timing["plant_cycle"] == "clocks cycle_tick -> cycle_reset"
    # The comparison can fail: the learner moved the gains and lowered the cost, and another
    # coupling through FMI 3.0 gives another file.
    rows = master.read_cycles(runs / "fmi3" / "cycles.csv")
    assert len({r["K1"] for r in rows}) > 3 and min(r["Q"] for r in rows[1:]) < 0.5 * rows[0]["Q"], rows
    jacobi = cycles_csv_of(3, sc.with_(coupling="jacobi", cycles=2), tmp_path / "j3").splitlines()
    assert len(jacobi) == 3 and jacobi[1:] != fmi2.splitlines()[1:3]
    info = json.loads((runs / "fmi3" / "run.json").read_text())
    assert info["fmi"] == 3 and info["timing"]["fmi"] == 3 and info["scenario"]["coupling"] == "held"
    assert {f["fmiVersion"] for f in info["fmus"].values()} == {"3.0"}
    assert info["fmus"]["plant"]["path"] == "dist/fmi3/em_actuator.fmu"
    # An FMI 2.0 run's run.json keeps the native master's fields (tests/test_native_master.py).
    assert "fmi" not in json.loads((runs / "fmi2" / "run.json").read_text())


def test_the_native_master_on_fmi3_gives_the_fmpy_masters_files_byte_for_byte(paper12, tmp_path):
    """The Rust side of step 9 (`native-master run --fmi 3`, tools/src/native/library3.rs and
    imported3.rs): the same 12 cycles through the native master on the FMI 3.0 FMUs give the
    fmpy master's FMI 3.0 cycles.csv and trace.csv byte for byte, through the Int32 cycle and
    through the plant's clock (and so the FMI 2.0 run's: the test above). run.json has the fmpy
    master's FMI 3.0 fields."""
    from test_native_master import build_native_master, run_native

    exe = build_native_master()
    sc, runs = paper12
    sc.save(tmp_path / "paper12.json")
    for name, extra in (("fmi3", []), ("clock", ["--plant-clock"]), ("clocks", ["--clocks"])):
        run_native(exe, "run", tmp_path / "paper12.json", "--fmi", 3, *extra, "--quiet", "--out", tmp_path / name)
        for f in ("cycles.csv", "trace.csv"):
            assert (tmp_path / name / f).read_bytes() == (runs / name / f).read_bytes(), (name, f)
        native, fmpy = (json.loads((d / name / "run.json").read_text()) for d in (tmp_path, runs))
        assert native["fmi"] == fmpy["fmi"] == 3
        assert native["fmus"] == fmpy["fmus"]
        for key in ("fmi", "plant_cycle", "macro_steps"):
            assert native["timing"][key] == fmpy["timing"][key], key
    # The scenario's own coupling "derivatives" is refused before anything runs, with the way out.
    out = run_native(exe, "run", PAPER_JSON, "--fmi", 3, "--cycles", 1, "--quiet", "--out", tmp_path / "d",
                     check=False)
    assert out.returncode != 0 and "no fmi3SetInputDerivatives" in out.stderr and "--coupling held" in out.stderr
    assert not (tmp_path / "d").exists()


def test_jacobi_through_fmi3_is_jacobi_through_fmi2(tmp_path):
    sc = paper(coupling="jacobi", cycles=3, record_every=0)
    fmi2 = cycles_csv_of(2, sc, tmp_path / "2")
    assert cycles_csv_of(3, sc, tmp_path / "3") == fmi2
    assert cycles_csv_of(3, sc, tmp_path / "c", plant_clock=True) == fmi2
    assert cycles_csv_of(3, sc, tmp_path / "k", clocks=True) == fmi2


def test_the_counters_output_clock_ticks_at_the_steps_that_end_a_cycle(tmp_path):
    """The counter's output clock cycle_tick under fmpy's FMU3Slave (em_mes.fmu.Fmu3.ticker):
    fmi3DoStep returns eventHandlingNeeded exactly at the steps that end at k * cycle_time (5 ms
    at h = 10 us: steps 500, 1000, 1500), fmi3GetClock reports it active in the Event Mode that
    follows and inactive after fmi3UpdateDiscreteStates, its Int32 cycle still counts (one step
    ahead, lead_steps = 1), and a step before the event is handled is refused by name."""
    import ctypes

    from em_mes.fmu import Fmu3

    k = Fmu3(FMU3_PATHS["cycle_counter"], "counter")
    try:
        assert k.event_mode_used
        k.setup(0.0, None)
        k.set_parameters({"cycle_time": 5e-3})
        k.enter_init()
        k.exit_init()
        tick = k.ticker("cycle_tick")
        h, ticks, cycles = 1e-5, [], []
        for n in range(1, 1601):
            if tick((n - 1) * h, h):
                ticks.append(n)
            cycles.append(k.get("cycle"))
        assert ticks == [500, 1000, 1500]
        # (cycles[n - 1] after step n: the counter changes after step 499, the tick is at 500.)
        assert cycles[497:500] == [0, 1, 1] and cycles[999] == 2 and cycles[-1] == 3
        # By hand: the step that ends the fourth cycle, then the clock before and after the update.
        vr = (ctypes.c_uint * 1)(k.var("cycle_tick").valueReference)
        event, terminate, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        t = 1600 * h
        while not event.value:
            assert k.dll.fmi3DoStep(k.c, t, h, True, *map(ctypes.byref, (event, terminate, early, last))) == 0
            t += h
        assert abs(t - 0.02) < 1e-12, t
        # Not in Event Mode yet: the next step is refused, with the clock named.
        assert k.dll.fmi3DoStep(k.c, t, h, True, *map(ctypes.byref, (event, terminate, early, last))) == 3
        assert "eventHandlingNeeded" in k.messages[-1] and "'cycle_tick'" in k.messages[-1], k.messages[-1]
    finally:
        k.close()
    k = Fmu3(FMU3_PATHS["cycle_counter"], "counter")
    try:
        k.setup(0.0, None)
        k.set_parameters({"cycle_time": 5e-3})
        k.enter_init()
        k.exit_init()
        vr = (ctypes.c_uint * 1)(k.var("cycle_tick").valueReference)
        active = (ctypes.c_bool * 1)()
        for n in range(500):
            assert k.dll.fmi3DoStep(k.c, n * h, h, True, *map(ctypes.byref, (event, terminate, early, last))) == 0
            assert event.value == (n == 499)
        assert k.dll.fmi3EnterEventMode(k.c) == 0
        assert k.dll.fmi3GetClock(k.c, vr, 1, active) == 0 and active[0]
        k._update_discrete_states()
        assert k.dll.fmi3GetClock(k.c, vr, 1, active) == 0 and not active[0]
        # An output clock is not set by the importer.
        active[0] = True
        assert k.dll.fmi3SetClock(k.c, vr, 1, active) == 3
        assert "only input clocks are set by the importer" in k.messages[-1], k.messages[-1]
    finally:
        k.close()


def test_fmi3_refuses_the_derivatives_coupling_and_strict_mode_by_name():
    from em_mes import master

    with pytest.raises(ValueError, match=r"no fmi3SetInputDerivatives.*coupling \"held\""):
        master.run(paper(cycles=1), progress=False, fmi=3)
    with pytest.raises(ValueError, match="strict mode checks the FMI 2.0 state machine"):
        master.run(paper(cycles=1, coupling="held"), progress=False, fmi=3, strict=True)
    # The FMI 2.0 FMUs under --fmi 3 (and the other way round) are refused before a step.
    with pytest.raises(ValueError, match=r"an FMI 2.0 FMU, but the run is FMI 3"):
        master.run(paper(cycles=1, coupling="held"), PLANT_FMU, None, progress=False, fmi=3)
    with pytest.raises(ValueError, match=r"an FMI 3.0 FMU, but the run is FMI 2"):
        master.run(paper(cycles=1, coupling="held"), PLANT3_FMU, None, progress=False, fmi=2)
    with pytest.raises(ValueError, match=r"cycle_reset is FMI 3.0's"):
        master.run(paper(cycles=1, coupling="held"), progress=False, fmi=2, plant_clock=True)


def test_fmi3_errors_name_the_fmu_the_call_and_the_variable():
    from em_mes import master

    sc = paper(cycles=1, coupling="held", record_every=0, controller={"learning": False})
    with pytest.raises(master.FmuCallError) as err:
        master.run(sc.with_(controller={"cost_kind": 7}), progress=False, fmi=3)
    text = str(err.value)
    assert text.startswith("controller: fmi3SetInt32(cost_kind) returned Error") and "outside [1, 2]" in text, text
    with pytest.raises(master.FmuCallError) as err:
        master.run(sc.with_(plant={"mass": -1.0}), progress=False, fmi=3)
    text = str(err.value)
    assert text.startswith("plant: fmi3SetFloat64(mass) returned Error") and "mass" in text, text
    with pytest.raises(master.FmuCallError) as err:
        master.run(sc.with_(plant={"x_start": 9e-3}), progress=False, fmi=3)
    text = str(err.value)
    assert text.startswith("plant: fmi3") and "i_start" in text, text


def test_the_plant_refuses_eventmodeused_false_as_ecos_instantiates_it(monkeypatch):
    """What Ecos does (docs/fmi3.md, Status): fmi3InstantiateCoSimulation with eventModeUsed =
    false. The plant, which has a clock, returns NULL with the reason; Fmu3 says so by name."""
    from em_mes.fmu import FmuCallError, Fmu3

    instantiate = FMU3Slave.instantiate
    monkeypatch.setattr(FMU3Slave, "instantiate", lambda self, **kw: instantiate(self, **{**kw, "eventModeUsed": False}))
    with pytest.raises(FmuCallError) as err:
        Fmu3(PLANT3_FMU, "plant")
    text = str(err.value)
    assert text.startswith("plant: fmi3InstantiateCoSimulation returned NULL") and "(cycle_reset)" in text, text
    assert "eventModeUsed = fmi3True is required" in text, text
    # The controller (input clock cycle_reset) and the counter (output clock cycle_tick) have
    # clocks too since the clock path: both refuse it the same way.
    for mid, clock in (("mes_controller", "(cycle_reset)"), ("cycle_counter", "(cycle_tick)")):
        with pytest.raises(FmuCallError) as err:
            Fmu3(FMU3_PATHS[mid], mid)
        assert "eventModeUsed = fmi3True is required" in str(err.value) and clock in str(err.value), str(err.value)


def test_em_mes_run_fmi3_on_the_command_line(tmp_path):
    from em_mes import master

    out2, out3 = tmp_path / "2", tmp_path / "3"
    common = [str(PAPER_JSON), "--cycles", "2", "--coupling", "held", "--quiet"]
    assert master.main(common + ["--out", str(out2)]) == 0
    assert master.main(common + ["--fmi", "3", "--out", str(out3)]) == 0
    assert (out3 / "cycles.csv").read_bytes() == (out2 / "cycles.csv").read_bytes()
    assert json.loads((out3 / "run.json").read_text())["fmi"] == 3
    # The scenario's own coupling is "derivatives": refused with the reason and the way out.
    proc = subprocess.run([sys.executable, "-m", "em_mes", "run", str(PAPER_JSON), "--fmi", "3", "--cycles", "1",
                           "--quiet", "--out", str(tmp_path / "d")], capture_output=True, text=True)
    assert proc.returncode == 2, proc
    assert "no fmi3SetInputDerivatives" in proc.stderr and "--coupling held" in proc.stderr, proc.stderr
    assert not (tmp_path / "d").exists()
    # --clocks on the command line (the counter beside the plant, or --counter), and refused
    # without --fmi 3 or with --counter alone.
    out_k = tmp_path / "k"
    assert master.main(common + ["--fmi", "3", "--clocks", "--counter", str(FMU3_PATHS["cycle_counter"]),
                                 "--out", str(out_k)]) == 0
    assert (out_k / "cycles.csv").read_bytes() == (out2 / "cycles.csv").read_bytes()
    for extra, needle in ((["--clocks"], "needs --fmi 3"), (["--fmi", "3", "--counter", "x.fmu"], "needs --clocks")):
        proc = subprocess.run([sys.executable, "-m", "em_mes", "run", str(PAPER_JSON), "--coupling", "held",
                               "--cycles", "1", "--quiet", "--out", str(tmp_path / "r"), *extra],
                              capture_output=True, text=True)
        assert proc.returncode == 2 and needle in proc.stderr, proc.stderr
    assert not (tmp_path / "r").exists()


def test_the_model_exchange_loop_through_fmi3_is_the_fmi2_loop_byte_for_byte(tmp_path, capsys):
    """The fmpy master's Model Exchange loop (em_mes.me_loop: scipy DOP853 over the plant's x, v,
    i and the controller's cost integral, the cycle end the controller's time event) through the
    FMI 3.0 FMUs (FMU3Model) and through the FMI 2.0 FMUs (FMU2Model): three cycles of
    scenarios/paper.json (the gains learned at the third) give the same cycles.csv and trace.csv byte for byte (the same
    equations, the same calls in the same order; the 40-cycle runs and their distance to the
    monolithic reference: docs/results.md). On the command line."""
    from em_mes import master

    out2, out3 = tmp_path / "2", tmp_path / "3"
    # (rtol 1e-8 for a short test: the claim is the same at any tolerance; the 40-cycle runs at
    # the default 1e-11 are in docs/results.md.)
    common = [str(PAPER_JSON), "--interface", "me", "--cycles", "3", "--rtol", "1e-8", "--quiet"]
    assert master.main(common + ["--out", str(out2)]) == 0
    assert master.main(common + ["--fmi", "3", "--out", str(out3)]) == 0
    for f in ("cycles.csv", "trace.csv"):
        assert (out3 / f).read_bytes() == (out2 / f).read_bytes(), f
    cycles = master.read_cycles(out3 / "cycles.csv")
    assert len(cycles) == 3 and cycles[2]["K1"] != cycles[0]["K1"], "the gains were learned"
    info = json.loads((out3 / "run.json").read_text())
    assert (info["fmi"], info["interface"]) == (3, "ModelExchange")
    assert {f["fmiVersion"] for f in info["fmus"].values()} == {"3.0"}
    assert info["timing"]["stats"]["time_events"] == 3
    # The Model Exchange loop passes the cycle through the Int32 `cycle`: no clock path there.
    with pytest.raises(SystemExit) as exit_:
        master.main([str(PAPER_JSON), "--fmi", "3", "--interface", "me", "--plant-clock", "--cycles", "1",
                     "--quiet", "--out", str(tmp_path / "c")])
    assert exit_.value.code == 2
    assert "--plant-clock is for Co-Simulation" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()
    with pytest.raises(SystemExit) as exit_:
        master.main([str(PAPER_JSON), "--fmi", "3", "--interface", "me", "--clocks", "--cycles", "1",
                     "--quiet", "--out", str(tmp_path / "k")])
    assert exit_.value.code == 2
    assert "--clocks: the clocks are FMI 3.0 Co-Simulation's" in capsys.readouterr().err
    assert not (tmp_path / "k").exists()


def test_the_native_master_runs_fmi3_model_exchange(tmp_path):
    """`native-master run --fmi 3 --interface me` (Imported3 as cosim::MeSlave, the same MeLoop):
    its files equal its FMI 2.0 Model Exchange run's byte for byte (checked in
    tools/tests/native_fmi3.rs too), and its Q agrees with the fmpy master's FMI 3.0 Model
    Exchange run to 1e-6 relative per cycle: the two masters' solvers differ (ode_solvers' and
    scipy's DOP853), as on FMI 2.0 (tests/test_me_loop.py), so not byte for byte."""
    from em_mes import master
    from test_native_master import build_native_master, run_native

    exe = build_native_master()
    common = ["run", PAPER_JSON, "--interface", "me", "--cycles", 3, "--quiet"]
    run_native(exe, *common, "--out", tmp_path / "n2")
    run_native(exe, *common, "--fmi", 3, "--out", tmp_path / "n3")
    for f in ("cycles.csv", "trace.csv"):
        assert (tmp_path / "n3" / f).read_bytes() == (tmp_path / "n2" / f).read_bytes(), f
    info = json.loads((tmp_path / "n3" / "run.json").read_text())
    assert (info["fmi"], info["interface"]) == (3, "ModelExchange")
    assert {f["fmiVersion"] for f in info["fmus"].values()} == {"3.0"}
    py = master.run(master.Scenario.load(PAPER_JSON).with_(cycles=3), progress=False, interface="me", fmi=3,
                    out_dir=tmp_path / "p3").q()
    native = [c["Q"] for c in master.read_cycles(tmp_path / "n3" / "cycles.csv")]
    assert len(native) == len(py) == 3
    assert max(abs(a - b) / b for a, b in zip(native, py)) < 1e-6, (native, py)
    # With a clock path it is refused before anything runs.
    out = run_native(exe, "run", PAPER_JSON, "--fmi", 3, "--interface", "me", "--clocks", "--cycles", 1, "--quiet",
                     "--out", tmp_path / "k", check=False)
    assert out.returncode != 0 and "are for Co-Simulation" in out.stderr, out.stderr
    assert not (tmp_path / "k").exists()


# --- Ecos (ecospy 0.7.2) on the FMI 3.0 FMUs ------------------------------------------------------


def ecos_run(path, parameters: dict, h: float, reads, chunks: int, steps: int) -> list[tuple]:
    """One FMU alone in Ecos: `parameters` as Ecos's parameter set, then `chunks` times `steps`
    steps, reading `reads` (identifier -> "real" or "integer") after each."""
    from em_mes import engines

    ecospy = engines.import_ecospy()
    structure = ecospy.EcosSimulationStructure()
    structure.add_model("m", str(path))
    structure.add_parameter_set("parameters", {f"m::{k}": v for k, v in parameters.items()})
    sim = ecospy.EcosSimulation(structure=structure, step_size=h)
    assert sim.init(parameter_set="parameters"), ecospy.EcosLib.get_last_error()
    rows = []
    for _ in range(chunks):
        sim.step(steps)
        rows.append(tuple(getattr(sim, f"get_{kind}")(f"m::{name}") for name, kind in reads.items()))
    sim.terminate()
    sim.free()
    return rows


def test_ecos_runs_the_fmi2_counter_and_controller():
    """Ecos loads FMI 3.0 Co-Simulation FMUs (through fmi4c) but instantiates them with
    eventModeUsed = false, which an FMU with clocks must refuse (2_3:90). Since the clock path
    all three FMI 3.0 FMUs have clocks, so none runs in Ecos (it would go on with the NULL
    instance and abort the process, as measured for the plant: docs/fmi3.md, Status); the
    refusal is checked through fmpy above. The FMI 2.0 counter and controller run in it."""
    counter = ecos_run(FMU_PATHS["cycle_counter"], {"cycle_time": 5e-3}, 1e-5, {"cycle": "integer"}, 6, 500)
    assert counter == [(1,), (2,), (3,), (4,), (5,), (6,)]
    reads = {"u": "real", "z1": "real", "x_ref": "real"}
    ctrl = ecos_run(FMU_PATHS["mes_controller"], {"x": 1e-5}, 1e-4, reads, 5, 100)
    # The comparison can fail: the controller's outputs moved from step to step.
    assert len({r[0] for r in ctrl}) == 5 and len({r[2] for r in ctrl}) == 5
