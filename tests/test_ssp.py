"""The SSP 1.0 file of the loop (em_mes.ssp), read back with fmpy.ssp.

fmpy.ssp.ssd.read_ssd validates the SSD against the SSP 1.0 XSD that fmpy bundles and returns
components, connectors (name and kind only), connections and parameter bindings; the connector
types and units, the Units and the DefaultExperiment are not in its object model, so the tests
read those from the XML directly.

fmpy.ssp.simulation.simulate_ssp is a fixed-step Jacobi master (all components step on the
previous step's connector values, zero-order hold, no input derivatives, every connector
starts at 0.0, the SSD's own ParameterBindings ignored). It cannot run this loop: the
controller's first step sees i = 0 A and the linearization is singular. The last test records
that as a strict xfail, so that a future fmpy that can run it makes the suite say so.
"""

from __future__ import annotations

import math
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.ssp.ssd import Component, find_components, get_connections, read_ssd, validate_tree
from lxml import etree

ROOT = Path(__file__).resolve().parent.parent
from em_mes import paths, ssp  # noqa: E402
from em_mes.scenario import Scenario  # noqa: E402

PLANT_FMU, CONTROLLER_FMU = paths.plant_fmu(), paths.controller_fmu()

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}

SCENARIO = Scenario(
    name="ssp_test",
    description="small scenario for the SSP export",
    step_size=5e-5,
    cycles=3,
    plant={"delta_stiffness": 158.0, "delta_damping": 0.0753, "mass": 0.3, "x_start": 2e-5},
    controller={
        "cycle_time": 0.5,
        "learning": False,
        "safeguard": True,
        "cost_kind": 2,
        "C_u": 1e-3,
        "delta_stiffness_max": 316,  # an int for a Real parameter: written as ssv:Real 316.0
    },
)

EXPECTED_CONNECTIONS = {
    ("plant", "x", "controller", "x"),
    ("plant", "v", "controller", "v"),
    ("plant", "acc", "controller", "acc"),
    ("plant", "i", "controller", "i"),
    ("controller", "u", "plant", "u"),
    (None, "cycle", "plant", "cycle"),
    (None, "cycle", "controller", "cycle"),
}


@pytest.fixture(scope="module")
def fmus():
    if not (PLANT_FMU.exists() and CONTROLLER_FMU.exists()):
        subprocess.run(
            ["cargo", "run", "--release", "-q", "-p", "tools", "--bin", "fmu-pack", "--", "build"],
            cwd=ROOT, check=True,
        )
    return PLANT_FMU, CONTROLLER_FMU


@pytest.fixture(scope="module")
def mds(fmus):
    return {"plant": read_model_description(str(fmus[0])), "controller": read_model_description(str(fmus[1]))}


@pytest.fixture(scope="module")
def ssp_file(fmus, tmp_path_factory):
    return ssp.write_ssp(tmp_path_factory.mktemp("ssp") / "loop.ssp", SCENARIO, *fmus)


@pytest.fixture(scope="module")
def ssp_component_binding(fmus, tmp_path_factory):
    return ssp.write_ssp(tmp_path_factory.mktemp("ssp") / "loop.ssp", SCENARIO, *fmus, binding="component")


def ssd_root(path):
    with zipfile.ZipFile(path) as z:
        return etree.fromstring(z.read("SystemStructure.ssd"))


def parsed_value(p):
    if p.type == "Real":
        return float(p.value)
    if p.type == "Integer":
        return int(p.value)
    if p.type == "Boolean":
        assert p.value in ("true", "false")
        return p.value == "true"
    raise AssertionError(p)


def expected_type(var):
    return {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}[var.type]


# --- archive and components --------------------------------------------------------------------

def test_archive_holds_ssd_and_both_fmus(ssp_file, fmus):
    with zipfile.ZipFile(ssp_file) as z:
        assert set(z.namelist()) == {
            "SystemStructure.ssd", "resources/em_actuator.fmu", "resources/mes_controller.fmu"
        }
        assert z.read("resources/em_actuator.fmu") == fmus[0].read_bytes()
        assert z.read("resources/mes_controller.fmu") == fmus[1].read_bytes()


def test_two_components_whose_sources_are_the_fmus_in_the_archive(ssp_file, tmp_path):
    ssd = read_ssd(str(ssp_file))  # validates against fmpy's SSP 1.0 schema
    assert ssd.version == "1.0" and ssd.name == SCENARIO.name
    components = find_components(ssd.system)
    assert all(isinstance(c, Component) for c in components)
    assert {c.name: (c.source, c.type) for c in components} == {
        "plant": ("resources/em_actuator.fmu", "application/x-fmu-sharedlibrary"),
        "controller": ("resources/mes_controller.fmu", "application/x-fmu-sharedlibrary"),
    }
    # the sources resolve inside the archive to the right FMUs
    with zipfile.ZipFile(ssp_file) as z:
        z.extractall(tmp_path)
    names = {c.name: read_model_description(str(tmp_path / c.source)).modelName for c in components}
    assert names == {"plant": "em_actuator", "controller": "mes_controller"}


# --- connections and connectors ----------------------------------------------------------------

def test_exact_set_of_connections(ssp_file):
    ssd = read_ssd(str(ssp_file))
    got = [(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections]
    assert len(got) == len(set(got))
    assert set(got) == EXPECTED_CONNECTIONS
    # fmpy's own resolution of the connections (what simulate_ssp would use)
    system = ssd.system.name
    resolved = {
        (f"{a.parent.name}.{a.name}", f"{b.parent.name}.{b.name}") for a, b in get_connections(ssd.system)
    }
    assert resolved == {
        (f"{s or system}.{sc}", f"{e}.{ec}") for s, sc, e, ec in EXPECTED_CONNECTIONS
    }


def test_cycle_is_one_integer_input_of_the_system(ssp_file):
    ssd = read_ssd(str(ssp_file))
    assert [(c.name, c.kind) for c in ssd.system.connectors] == [("cycle", "input")]
    root = ssd_root(ssp_file)
    (conn,) = root.findall("ssd:System/ssd:Connectors/ssd:Connector", NS)
    assert [etree.QName(t).localname for t in conn] == ["Integer"]
    assert etree.QName(conn[0]).namespace == NS["ssc"]


def test_connector_kinds_types_and_units_match_the_fmus(ssp_file, mds):
    ssd = read_ssd(str(ssp_file))
    for comp in find_components(ssd.system):
        md = mds[comp.name]
        io = [v for v in md.modelVariables if v.causality in ("input", "output")]
        # every input, then every output, in model-description order
        expected = [(v.name, v.causality) for v in io if v.causality == "input"]
        expected += [(v.name, v.causality) for v in io if v.causality == "output"]
        assert [(c.name, c.kind) for c in comp.connectors] == expected
    root = ssd_root(ssp_file)
    unit_names = {u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)}
    for comp in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        variables = {v.name: v for v in mds[comp.get("name")].modelVariables}
        connectors = comp.findall("ssd:Connectors/ssd:Connector", NS)
        assert connectors
        for c in connectors:
            var = variables[c.get("name")]
            assert c.get("kind") == var.causality
            (t,) = list(c)
            assert etree.QName(t).namespace == NS["ssc"]
            assert etree.QName(t).localname == expected_type(var)
            if var.type == "Real" and var.unit:
                assert t.get("unit") == var.unit
                assert var.unit in unit_names
    # spot checks of the loop's signals
    by_name = {
        (comp.get("name"), c.get("name")): (c.get("kind"), etree.QName(c[0]).localname, c[0].get("unit"))
        for comp in root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
        for c in comp.findall("ssd:Connectors/ssd:Connector", NS)
    }
    assert by_name[("plant", "u")] == ("input", "Real", "V")
    assert by_name[("plant", "cycle")] == ("input", "Integer", None)
    assert by_name[("controller", "cycle")] == ("input", "Integer", None)
    assert by_name[("controller", "u")] == ("output", "Real", "V")
    for name, unit in (("x", "m"), ("v", "m/s"), ("acc", "m/s2"), ("i", "A")):
        assert by_name[("plant", name)] == ("output", "Real", unit)
        assert by_name[("controller", name)] == ("input", "Real", unit)


def test_units_carry_the_fmus_base_units(ssp_file, mds):
    ssd = read_ssd(str(ssp_file))
    defs = {u.name: u.baseUnit for md in mds.values() for u in md.unitDefinitions}
    assert {u.name for u in ssd.units} >= {"V", "m", "m/s", "m/s2", "A", "N/m", "kg/s"}
    for u in ssd.units:
        b = defs[u.name]
        assert (u.kg, u.m, u.s, u.A, u.K, u.mol, u.cd, u.rad, u.factor, u.offset) == (
            b.kg, b.m, b.s, b.A, b.K, b.mol, b.cd, b.rad, b.factor, b.offset
        )


# --- parameters --------------------------------------------------------------------------------

def test_system_binding_has_hierarchical_names_and_the_scenarios_values(ssp_file, mds):
    ssd = read_ssd(str(ssp_file))
    assert all(not c.parameterBindings for c in find_components(ssd.system))
    (binding,) = ssd.system.parameterBindings
    assert binding.source is None and binding.prefix is None
    (pset,) = binding.parameterValues
    got = {p.name: p for p in pset.parameters}
    expected = {f"plant.{k}": v for k, v in SCENARIO.plant.items()}
    expected |= {f"controller.{k}": v for k, v in SCENARIO.controller.items()}
    assert set(got) == set(expected)
    for name, value in expected.items():
        component, var_name = name.split(".", 1)
        var = next(v for v in mds[component].modelVariables if v.name == var_name)
        p = got[name]
        assert p.type == expected_type(var), name
        assert parsed_value(p) == value, name
        assert type(parsed_value(p)) is {"Real": float, "Integer": int, "Boolean": bool}[var.type], name
        assert p.unit == (var.unit if var.type == "Real" else None), name


def test_component_bindings_have_bare_names(ssp_component_binding):
    ssd = read_ssd(str(ssp_component_binding))
    assert not ssd.system.parameterBindings
    for comp in find_components(ssd.system):
        (binding,) = comp.parameterBindings
        (pset,) = binding.parameterValues
        values = {p.name: parsed_value(p) for p in pset.parameters}
        assert values == getattr(SCENARIO, comp.name)


def test_no_binding_without_parameters(fmus, tmp_path):
    path = ssp.write_ssp(tmp_path / "bare.ssp", Scenario(name="bare"), *fmus)
    ssd = read_ssd(str(path))
    assert not ssd.system.parameterBindings
    assert all(not c.parameterBindings for c in find_components(ssd.system))


@pytest.mark.parametrize(
    "plant, controller, error",
    [
        ({"no_such_parameter": 1.0}, {}, KeyError),
        ({"x": 0.0}, {}, ValueError),  # an output (initial calculated)
        ({"i_start": 0.5}, {}, ValueError),  # a calculatedParameter
        ({}, {"learning": 1}, TypeError),  # Boolean needs a bool
        ({}, {"cost_kind": 1.5}, TypeError),
        ({"mass": True}, {}, TypeError),
        ({"mass": math.inf}, {}, ValueError),
    ],
)
def test_bad_parameters_are_rejected(fmus, tmp_path, plant, controller, error):
    with pytest.raises(error):
        ssp.write_ssp(tmp_path / "bad.ssp", Scenario(plant=plant, controller=controller), *fmus)
    assert not (tmp_path / "bad.ssp").exists()


# --- experiment --------------------------------------------------------------------------------

def test_default_experiment_and_master_annotation(ssp_file):
    root = ssd_root(ssp_file)
    (exp,) = root.findall("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0
    assert float(exp.get("stopTime")) == pytest.approx(SCENARIO.cycles * SCENARIO.controller["cycle_time"])
    (annotation,) = exp.findall("ssd:Annotations/ssc:Annotation", NS)
    assert annotation.get("type") == ssp.MASTER_ANNOTATION
    (master,) = list(annotation)
    assert float(master.get("stepSize")) == SCENARIO.step_size
    assert float(master.get("cycleTime")) == SCENARIO.controller["cycle_time"]
    assert int(master.get("cycles")) == SCENARIO.cycles
    deriv = master.find(f"{{{ssp.MASTER_NS}}}InputDerivatives")
    assert (deriv.get("startElement"), deriv.get("startConnector"), deriv.get("endElement"),
            deriv.get("endConnector"), deriv.get("order")) == ("controller", "u", "plant", "u", "2")


# --- schema ------------------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["system", "component"])
def test_xml_validates_against_fmpys_ssp_schema(which, ssp_file, ssp_component_binding):
    root = ssd_root(ssp_file if which == "system" else ssp_component_binding)
    assert root.tag == f"{{{NS['ssd']}}}SystemStructureDescription"
    validate_tree(root, "SystemStructureDescription.xsd")  # raises on any error
    # The SSD schema admits inline parameter sets only as lax xs:any: check them on their own.
    psets = root.findall(".//ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS)
    assert psets
    for pset in psets:
        validate_tree(etree.fromstring(etree.tostring(pset)), "SystemStructureParameterValues.xsd")
    ssp.validate(ssp_file if which == "system" else ssp_component_binding)


def test_schema_check_catches_a_broken_ssd(ssp_file):
    xml = zipfile.ZipFile(ssp_file).read("SystemStructure.ssd")
    broken = xml.replace(b'kind="input"', b'kind="sideways"', 1)
    with pytest.raises(ValueError, match="kind"):
        ssp.validate_xml(broken)


# --- fmpy's SSP master -------------------------------------------------------------------------

@pytest.mark.xfail(
    raises=FMICallException,
    strict=True,
    reason="fmpy.ssp.simulate_ssp starts every connector at 0.0 and exchanges nothing in "
           "Initialization Mode: the controller's first step sees i = 0 A (singular "
           "linearization, fmi2Discard). Even with initial values patched in it is a Jacobi master "
           "with zero-order hold and no input derivatives, on which this loop diverges (tried: "
           "armature hits the magnet at t = 0.032 s, h = 1e-5 s).",
)
def test_fmpy_simulate_ssp_runs_a_short_stretch(ssp_file, tmp_path, monkeypatch):
    import tempfile

    from fmpy.ssp.simulation import simulate_ssp

    # simulate_ssp unzips into tempfile.mkdtemp() and leaves the dirs behind when a step fails
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))

    ssd = read_ssd(str(ssp_file))
    (pset,) = ssd.system.parameterBindings[0].parameterValues
    h, cycle_time = SCENARIO.step_size, SCENARIO.controller["cycle_time"]
    result = simulate_ssp(
        str(ssp_file), stop_time=20 * h, step_size=h, parameter_set=pset,
        input={"cycle": lambda t: math.floor((t + h) / cycle_time + 1e-9)},
    )
    assert len(result) == 20 and all(math.isfinite(x) for x in result["plant.x"])
