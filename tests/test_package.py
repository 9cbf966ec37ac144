"""The FMU as a file: what importers and checkers see before anything runs."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from conftest import ROOT

# The 34 functions every FMI 2.0 Co-Simulation FMU must export (fmi2Functions.h), also those
# for capabilities it does not claim.
FMI2_CS_FUNCTIONS = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
]


def test_the_list_has_34_distinct_functions():
    assert len(set(FMI2_CS_FUNCTIONS)) == 34


def test_zip_layout(plant_zip):
    names = set(plant_zip.namelist())
    assert {"modelDescription.xml", "binaries/linux64/em_actuator.so", "documentation/index.html"} <= names
    assert all("\\" not in n for n in names), names


def test_fmpy_validate_reports_no_problem(plant_fmu):
    problems = validate_fmu(str(plant_fmu))
    assert problems == [], "\n".join(problems)


def test_fmpy_validate_cli(plant_fmu):
    r = subprocess.run([sys.executable, "-m", "fmpy.cli", "validate", str(plant_fmu)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "No problems found" in r.stdout, r.stdout + r.stderr


def test_fmutool_check_reports_no_error(plant_fmu):
    fmutool = Path(sys.executable).parent / "fmutool"
    if not fmutool.exists():
        fmutool = shutil.which("fmutool")
    assert fmutool, "fmutool (fmu-manipulation-toolbox) is not installed in the test environment"
    r = subprocess.run([str(fmutool), "-input", str(plant_fmu), "-check"], capture_output=True, text=True)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out
    levels = [line.split("|", 1)[0].strip() for line in out.splitlines() if "|" in line]
    assert levels, f"unexpected fmutool output:\n{out}"
    bad = [line for line in out.splitlines() if re.match(r"\s*(ERROR|FATAL|CRITICAL|WARNING)\b", line)]
    assert bad == [], out
    assert "compliant with FMI-2.0" in out, out
    assert "No semantic error" in out, out


def test_binary_exports_all_34_cs_functions(plant_zip, tmp_path):
    so = tmp_path / "em_actuator.so"
    so.write_bytes(plant_zip.read("binaries/linux64/em_actuator.so"))
    r = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True)
    exported = {}
    for line in r.stdout.splitlines():
        parts = line.split()
        if len(parts) >= 3:
            exported[parts[2]] = parts[1]
    missing = [f for f in FMI2_CS_FUNCTIONS if f not in exported]
    assert missing == [], f"not exported: {missing}"
    not_code = {f: exported[f] for f in FMI2_CS_FUNCTIONS if exported[f] not in ("T", "t")}
    assert not_code == {}, f"exported but not as code: {not_code}"
    extra = sorted(s for s in exported if s.startswith("fmi2") and s not in FMI2_CS_FUNCTIONS)
    assert extra == [], f"unexpected fmi2 symbols: {extra}"


def test_documentation_describes_the_reset_semantics(plant_zip):
    html = plant_zip.read("documentation/index.html").decode("utf-8")
    assert html.lstrip().lower().startswith(("<!doctype html", "<html")), html[:200]
    text = re.sub(r"<[^>]+>", "", html)
    text = re.sub(r"\s+", " ", text).lower()
    assert "cycle" in text
    assert "reset" in text
    assert "at the end of the step" in text, "the documentation must say that the reset is applied at the END of the step"
    # The variables are documented too, with their units.
    for name in ("x_start", "v_start", "i_start", "max_substep", "resets"):
        assert name in text, name


def test_packaged_model_description_equals_the_committed_one(plant_zip):
    packaged = plant_zip.read("modelDescription.xml")
    committed = (ROOT / "modelDescription" / "em_actuator" / "modelDescription.xml").read_bytes()
    assert packaged == committed, (
        "dist/em_actuator.fmu carries a different modelDescription.xml than modelDescription/em_actuator/: "
        "run `cargo run -p tools --bin fmu-pack -- model-descriptions` and rebuild"
    )


def test_every_real_has_a_unit_and_every_variable_a_description(plant_md, plant_zip):
    defined_units = {u.name for u in plant_md.unitDefinitions}
    problems = []
    for v in plant_md.modelVariables:
        if not (v.description and v.description.strip()):
            problems.append(f"{v.name}: no description")
        if v.type == "Real":
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            if not unit:
                problems.append(f"{v.name}: Real without a unit")
            elif unit not in defined_units:
                problems.append(f"{v.name}: unit {unit!r} is not in UnitDefinitions")
    assert problems == [], "\n".join(problems)
    # And in the raw XML (fmpy fills some attributes in from defaults).
    root = ET.fromstring(plant_zip.read("modelDescription.xml"))
    for sv in root.iter("ScalarVariable"):
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit"), sv.get("name")


def test_expected_interface(plant_md):
    """The variables the masters and the README rely on, with their causality."""
    by_name = {v.name: v for v in plant_md.modelVariables}
    parameters = [
        "mass", "coil_resistance", "damping", "spring_stiffness", "spring_rest_position", "coil_a", "coil_b",
        "delta_stiffness", "delta_damping", "x_start", "v_start", "max_substep",
    ]
    for n in parameters:
        assert by_name[n].causality == "parameter" and by_name[n].variability == "fixed", n
    assert by_name["i_start"].causality == "calculatedParameter"
    assert (by_name["u"].causality, by_name["u"].type, by_name["u"].unit) == ("input", "Real", "V")
    assert (by_name["cycle"].causality, by_name["cycle"].type, by_name["cycle"].variability) == ("input", "Integer", "discrete")
    for n in ("x", "v", "acc", "i", "magnetic_force"):
        assert (by_name[n].causality, by_name[n].type) == ("output", "Real"), n
    assert (by_name["resets"].causality, by_name["resets"].type) == ("output", "Integer")
    cs = plant_md.coSimulation
    assert cs.canInterpolateInputs and cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canNotUseMemoryManagementFunctions
    assert float(plant_md.defaultExperiment.stepSize) == pytest.approx(1e-5)


def test_platform_and_version(make_slave):
    s = make_slave()
    assert s.fmu.getTypesPlatform() == "default"
    assert s.fmu.getVersion() == "2.0"
