"""The plant packaged as FMI 3.0 Co-Simulation (dist/fmi3/em_actuator.fmu) through fmpy: the
archive and its modelDescription (fmpy's validation with no message, units on every Float64,
the clock, the committed copy), a run under a voltage input compared with the FMI 2.0 plant
(dist/em_actuator.fmu) under the same input (through the Int32 `cycle` path and through the
clock `cycle_reset`), and FMU states (a serialized state continues bit for bit in another
instance; a tampered one is refused with fmi3Error).
"""

from __future__ import annotations

import json
import math
import struct
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from conftest import H, PLANT_FMU, ROOT

PLANT3_FMU = ROOT / "dist" / "fmi3" / "em_actuator.fmu"
COMMITTED3 = ROOT / "modelDescription" / "fmi3" / "em_actuator" / "modelDescription.xml"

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


def test_fmpy_validates_the_fmi3_plant_with_no_message():
    assert validate_fmu(str(PLANT3_FMU)) == []


def test_the_archive_has_the_fmi3_layout_and_the_committed_model_description():
    with zipfile.ZipFile(PLANT3_FMU) as z:
        names = set(z.namelist())
        assert names == {
            "modelDescription.xml",
            "binaries/x86_64-linux/em_actuator.so",
            "documentation/index.html",
        }
        assert z.read("modelDescription.xml") == COMMITTED3.read_bytes(), (
            "dist/fmi3/em_actuator.fmu carries another modelDescription.xml than modelDescription/fmi3/em_actuator/"
        )
        doc = z.read("documentation/index.html").decode()
        assert "FMI 3.0 Co-Simulation" in doc and "cycle_reset" in doc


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
