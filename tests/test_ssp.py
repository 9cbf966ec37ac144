"""The SSP 1.0 file of the loop for the co-simulation engines (em_mes.ssp), read back with
fmpy.ssp and checked against what libcosim and Ecos parse (docs/design.md, "Masters that hold
the voltage"). Running it in the engines: tests/test_engines.py.

fmpy.ssp.ssd.read_ssd validates the SSD against the SSP 1.0 XSD that fmpy bundles and returns
components, connectors (name and kind only), connections and parameter bindings; the connector
types and units, the Units and the DefaultExperiment are not in its object model, so the tests
read those from the XML directly.
"""

from __future__ import annotations

import math
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import Component, find_components, get_connections, read_ssd, validate_tree
from lxml import etree

ROOT = Path(__file__).resolve().parent.parent
from em_mes import ssp  # noqa: E402
from em_mes.scenario import Scenario  # noqa: E402

FMUS = ssp.default_fmus()

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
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
    ("counter", "cycle", "plant", "cycle"),
    ("counter", "cycle", "controller", "cycle"),
}
SOURCES = {"plant": "resources/em_actuator.fmu", "controller": "resources/mes_controller.fmu",
           "counter": "resources/cycle_counter.fmu"}
MODELS = {"plant": "em_actuator", "controller": "mes_controller", "counter": "cycle_counter"}


@pytest.fixture(scope="module")
def fmus():
    if not all(p.exists() for p in FMUS.values()):
        subprocess.run(
            ["cargo", "run", "--release", "-q", "-p", "tools", "--bin", "fmu-pack", "--", "build"],
            cwd=ROOT, check=True,
        )
    return FMUS


@pytest.fixture(scope="module")
def mds(fmus):
    return {c: read_model_description(str(p)) for c, p in fmus.items()}


@pytest.fixture(scope="module")
def ssp_file(fmus, tmp_path_factory):
    return ssp.write_ssp(tmp_path_factory.mktemp("ssp") / "loop.ssp", SCENARIO, fmus)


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

def test_archive_holds_the_ssd_and_the_three_fmus(ssp_file, fmus):
    with zipfile.ZipFile(ssp_file) as z:
        assert set(z.namelist()) == {"SystemStructure.ssd", *SOURCES.values()}
        for c, source in SOURCES.items():
            assert z.read(source) == fmus[c].read_bytes()


def test_three_components_whose_sources_are_the_fmus_in_the_archive(ssp_file, tmp_path):
    ssd = read_ssd(str(ssp_file))  # validates against fmpy's SSP 1.0 schema
    assert ssd.version == "1.0" and ssd.name == SCENARIO.name
    components = find_components(ssd.system)
    assert all(isinstance(c, Component) for c in components)
    assert {c.name: (c.source, c.type) for c in components} == {
        c: (source, "application/x-fmu-sharedlibrary") for c, source in SOURCES.items()
    }
    with zipfile.ZipFile(ssp_file) as z:
        z.extractall(tmp_path)
    names = {c.name: read_model_description(str(tmp_path / c.source)).modelName for c in components}
    assert names == MODELS


def test_the_engines_parse_it_as_they_do(ssp_file):
    """What libcosim (boost property_tree) and Ecos (pugixml) need and fmpy's schema does not
    check: the literal prefixes, every namespace on the root, no System connectors, every
    connection from a component."""
    xml = zipfile.ZipFile(ssp_file).read("SystemStructure.ssd").decode()
    head = xml[: xml.index(">", xml.index("<ssd:SystemStructureDescription"))]
    for prefix, uri in NS.items():
        assert f'xmlns:{prefix}="{uri}"' in head, prefix
    root = ssd_root(ssp_file)
    assert root.findall("ssd:System/ssd:Connectors", NS) == []
    for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS):
        assert c.get("startElement") in SOURCES and c.get("endElement") in SOURCES
    for el in root.iter():
        assert etree.QName(el).namespace in NS.values(), el.tag
        assert el.prefix in NS, el.tag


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


def test_connector_kinds_types_and_units_match_the_fmus(ssp_file, mds):
    ssd = read_ssd(str(ssp_file))
    for comp in find_components(ssd.system):
        md = mds[comp.name]
        connected = {e for _, _, el, e in EXPECTED_CONNECTIONS if el == comp.name}
        # every connected input (fmpy misreads an input nothing feeds), then every output, in
        # model-description order
        expected = [(v.name, "input") for v in md.modelVariables if v.causality == "input" and v.name in connected]
        expected += [(v.name, "output") for v in md.modelVariables if v.causality == "output"]
        assert [(c.name, c.kind) for c in comp.connectors] == expected
        assert {n for n, k in expected if k == "input"} == connected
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
    assert by_name[("counter", "cycle")] == ("output", "Integer", None)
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

def test_component_bindings_have_bare_names_one_set_name_and_exact_types(ssp_file, mds):
    ssd = read_ssd(str(ssp_file))
    assert not ssd.system.parameterBindings  # ignored by both engines
    expected = {
        "plant": SCENARIO.plant,
        # the engines are Jacobi masters: coupling 2 unless the scenario says otherwise
        "controller": {**SCENARIO.controller, "coupling": 2},
        "counter": {"cycle_time": SCENARIO.controller["cycle_time"], "lead_steps": 1},
    }
    for comp in find_components(ssd.system):
        (binding,) = comp.parameterBindings
        (pset,) = binding.parameterValues
        assert pset.name == ssp.PARAMETER_SET == "parameters"  # Ecos: init(parameter_set="parameters")
        got = {p.name: p for p in pset.parameters}
        assert {n: parsed_value(p) for n, p in got.items()} == expected[comp.name]
        variables = {v.name: v for v in mds[comp.name].modelVariables}
        for name, p in got.items():
            var = variables[name]
            assert p.type == expected_type(var), name  # libcosim applies only the exact type
            assert type(parsed_value(p)) is {"Real": float, "Integer": int, "Boolean": bool}[var.type], name
            assert p.unit == (var.unit if var.type == "Real" else None), name


def test_a_scenario_coupling_is_kept(fmus, tmp_path):
    sc = SCENARIO.with_(controller={"coupling": 4})
    ssd = read_ssd(str(ssp.write_ssp(tmp_path / "auto.ssp", sc, fmus)))
    (c,) = [c for c in find_components(ssd.system) if c.name == "controller"]
    assert {p.name: p.value for p in c.parameterBindings[0].parameterValues[0].parameters}["coupling"] == "4"


def test_without_parameters_only_the_engines_settings_are_bound(fmus, tmp_path):
    path = ssp.write_ssp(tmp_path / "bare.ssp", Scenario(name="bare"), fmus)
    ssd = read_ssd(str(path))
    bound = {c.name: {p.name for b in c.parameterBindings for s in b.parameterValues for p in s.parameters}
             for c in find_components(ssd.system)}
    assert bound == {"plant": set(), "controller": {"coupling"}, "counter": {"cycle_time", "lead_steps"}}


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
        ssp.write_ssp(tmp_path / "bad.ssp", Scenario(plant=plant, controller=controller), fmus)
    assert not (tmp_path / "bad.ssp").exists()


# --- experiment --------------------------------------------------------------------------------

def test_default_experiment_and_the_osp_step(ssp_file, fmus, tmp_path):
    root = ssd_root(ssp_file)
    (exp,) = root.findall("ssd:DefaultExperiment", NS)
    assert float(exp.get("startTime")) == 0.0
    assert float(exp.get("stopTime")) == pytest.approx(SCENARIO.cycles * SCENARIO.controller["cycle_time"])
    (annotation,) = exp.findall("ssd:Annotations/ssc:Annotation", NS)
    assert annotation.get("type") == "com.opensimulationplatform"
    (algo,) = annotation.findall("osp:Algorithm/osp:FixedStepAlgorithm", NS)
    # libcosim takes its step from here (and crashes without it); one worker thread
    assert float(algo.get("baseStepSize")) == SCENARIO.step_size and algo.get("numWorkerThreads") == "1"
    other = ssd_root(ssp.write_ssp(tmp_path / "h.ssp", SCENARIO, fmus, step_size=1e-4))
    (algo,) = other.findall(".//osp:FixedStepAlgorithm", NS)
    assert float(algo.get("baseStepSize")) == 1e-4


# --- schema ------------------------------------------------------------------------------------

def test_xml_validates_against_fmpys_ssp_schema(ssp_file):
    root = ssd_root(ssp_file)
    assert root.tag == f"{{{NS['ssd']}}}SystemStructureDescription"
    validate_tree(root, "SystemStructureDescription.xsd")  # raises on any error
    # The SSD schema admits inline parameter sets only as lax xs:any: check them on their own.
    psets = root.findall(".//ssd:ParameterBinding/ssd:ParameterValues/ssv:ParameterSet", NS)
    assert psets
    for pset in psets:
        validate_tree(etree.fromstring(etree.tostring(pset)), "SystemStructureParameterValues.xsd")
    ssp.validate(ssp_file)


def test_schema_check_catches_a_broken_ssd(ssp_file):
    xml = zipfile.ZipFile(ssp_file).read("SystemStructure.ssd")
    broken = xml.replace(b'kind="input"', b'kind="sideways"', 1)
    with pytest.raises(ValueError, match="kind"):
        ssp.validate_xml(broken)
