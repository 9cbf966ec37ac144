"""The loop as an SSP 1.0 file (System Structure and Parameterization, Modelica Association).

    from ssp import write_ssp
    write_ssp("results/paper.ssp", Scenario.load("scenarios/paper.json"))

    em-mes ssp scenarios/paper.json -o results/paper.ssp [--binding component]

The .ssp is a zip holding SystemStructure.ssd and the two FMUs under resources/. The SSD
describes one System with

* two Components, `plant` (resources/em_actuator.fmu) and `controller`
  (resources/mes_controller.fmu), each with a Connector for every input and output variable
  of its FMU (kind = the FMI 2.0 causality; type ssc:Real with the variable's unit,
  ssc:Integer or ssc:Boolean);
* one System Connector `cycle` (kind input, ssc:Integer): the cycle counter the master raises
  every cycle_time. SSP has no notion of a counter or an event source, so the counter is an
  input of the System, connected to both components' `cycle` inputs; that expresses exactly
  "both FMUs see the same value, set from outside" (fmpy.ssp.simulate_ssp feeds a System
  input from its `input={'cycle': f}` argument);
* the Connections plant.{x,v,acc,i} -> controller.{x,v,acc,i}, controller.u -> plant.u,
  cycle -> plant.cycle and cycle -> controller.cycle;
* the scenario's parameters as a ParameterBinding with an inline ssv:ParameterSet. With
  binding="system" (default) the binding sits on the System and the names are the SSP
  hierarchical names `plant.mass`, `controller.learning`, ...; with binding="component" each
  Component carries its own binding with the bare FMU variable names (both forms are
  defined by the SSP 1.0 ParameterBinding rules). Each value's type (ssv:Real with unit,
  ssv:Integer, ssv:Boolean) is the FMU variable's type, not the JSON value's;
* ssd:Units with the FMUs' unit definitions that the connectors and parameters reference;
* ssd:DefaultExperiment startTime = 0, stopTime = cycles * cycle_time, with an annotation
  (type "local.em_mes.master") that records what SSP 1.0 cannot express: the communication
  step, the cycle period of the `cycle` input, the Gauss-Seidel order plant -> controller of
  tools/master.py, and that controller.u is to be passed to plant.u with its first and
  second time derivatives (fmi2GetRealOutputDerivatives -> fmi2SetRealInputDerivatives).

The SSD validates against the SSP 1.0 schema that fmpy bundles (fmpy/ssp/schema), and each
inline ParameterSet against SystemStructureParameterValues.xsd; `validate()` checks both.
"""

from __future__ import annotations

import argparse
import math
import sys
import zipfile
from pathlib import Path

from lxml import etree
from fmpy import read_model_description

from . import paths
from .scenario import Scenario

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
MASTER_NS = "urn:em-mes:ssp-master:1"
NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS}
MASTER_ANNOTATION = "local.em_mes.master"

PLANT, CONTROLLER, SYSTEM = "plant", "controller", "em_mes_loop"
CYCLE = "cycle"
MEASURED = ("x", "v", "acc", "i")
SSD_ENTRY = "SystemStructure.ssd"


def _ssd(tag):
    return f"{{{SSD_NS}}}{tag}"


def _ssc(tag):
    return f"{{{SSC_NS}}}{tag}"


def _ssv(tag):
    return f"{{{SSV_NS}}}{tag}"


def connections(plant: str = PLANT, controller: str = CONTROLLER):
    """The loop's connections as (startElement, startConnector, endElement, endConnector);
    startElement None is the System itself."""
    return (
        [(plant, name, controller, name) for name in MEASURED]
        + [(controller, "u", plant, "u"), (None, CYCLE, plant, CYCLE), (None, CYCLE, controller, CYCLE)]
    )


def _field(scenario, key, default=None):
    if isinstance(scenario, dict):
        return scenario.get(key, default)
    return getattr(scenario, key, default)


def _unit(var):
    if var.unit:
        return var.unit
    if var.declaredType is not None and getattr(var.declaredType, "unit", None):
        return var.declaredType.unit
    return None


def _double(value: float) -> str:
    if not math.isfinite(value):
        raise ValueError(f"non-finite value {value!r}")
    return repr(float(value))


def _parameter_value(component: str, var, value):
    """The SSP type and lexical value of a scenario entry for the FMU variable `var`."""
    where = f"{component}.{var.name}"
    if var.type == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{where} is Real, got {value!r}")
        return "Real", _double(value)
    if var.type == "Integer":
        if isinstance(value, bool) or not isinstance(value, int):
            if not (isinstance(value, float) and value.is_integer()):
                raise TypeError(f"{where} is Integer, got {value!r}")
        value = int(value)
        if not -(2**31) <= value < 2**31:
            raise ValueError(f"{where} = {value} does not fit xs:int / fmi2Integer")
        return "Integer", str(value)
    if var.type == "Boolean":
        if not isinstance(value, bool):
            raise TypeError(f"{where} is Boolean, got {value!r}")
        return "Boolean", "true" if value else "false"
    if var.type == "String":
        return "String", str(value)
    raise TypeError(f"{where}: parameters of type {var.type} are not supported")


def _check_bindable(component: str, md, params: dict) -> dict:
    """The FMU variables for the scenario's parameter names; only variables SSP 1.0 lets a
    binding change (FMI 2.0: variability != constant and initial exact or approx)."""
    variables = {v.name: v for v in md.modelVariables}
    out = {}
    for name in params:
        var = variables.get(name)
        if var is None:
            raise KeyError(f"{component}: {md.modelName} has no variable {name!r}")
        if var.variability == "constant" or var.initial not in ("exact", "approx"):
            raise ValueError(
                f"{component}.{name} (causality {var.causality}, variability {var.variability}, "
                f"initial {var.initial}) cannot be parameterized"
            )
        out[name] = var
    return out


class _Units:
    """The unit definitions of both FMUs; collects the ones the SSD references."""

    def __init__(self, *mds):
        self.defs = {}
        for md in mds:
            for u in md.unitDefinitions:
                b = u.baseUnit
                key = (b.kg, b.m, b.s, b.A, b.K, b.mol, b.cd, b.rad, b.factor, b.offset) if b else None
                if u.name in self.defs and self.defs[u.name] != key:
                    raise ValueError(f"unit {u.name!r} is defined differently in the two FMUs")
                self.defs[u.name] = key
        self.used = []

    def use(self, name):
        if name is None:
            return None
        if name not in self.defs:
            raise ValueError(f"unit {name!r} has no UnitDefinition in the FMUs")
        if name not in self.used:
            self.used.append(name)
        return name

    def fill(self, parent, names):
        for name in names:
            unit = etree.SubElement(parent, _ssc("Unit"), name=name)
            base = etree.SubElement(unit, _ssc("BaseUnit"))
            key = self.defs[name]
            if key is None:
                continue
            for attr, value in zip(("kg", "m", "s", "A", "K", "mol", "cd", "rad"), key[:8]):
                if value:
                    base.set(attr, str(value))
            if key[8] != 1.0:
                base.set("factor", _double(key[8]))
            if key[9] != 0.0:
                base.set("offset", _double(key[9]))


def _connectors(parent, md, units: _Units):
    conns = etree.SubElement(parent, _ssd("Connectors"))
    for causality in ("input", "output"):
        for var in md.modelVariables:
            if var.causality != causality:
                continue
            c = etree.SubElement(conns, _ssd("Connector"), name=var.name, kind=causality)
            if var.type == "Real":
                t = etree.SubElement(c, _ssc("Real"))
                unit = units.use(_unit(var))
                if unit is not None:
                    t.set("unit", unit)
            elif var.type in ("Integer", "Boolean", "String"):
                etree.SubElement(c, _ssc(var.type))
            else:
                raise TypeError(f"{md.modelName}.{var.name}: connector type {var.type} not supported")
    return conns


def _parameter_set(parent, name: str, entries, units: _Units):
    """ssd:ParameterBindings/ParameterBinding/ParameterValues/ssv:ParameterSet with the
    entries (ssp_name, var, value)."""
    bindings = etree.SubElement(parent, _ssd("ParameterBindings"))
    binding = etree.SubElement(bindings, _ssd("ParameterBinding"))
    values = etree.SubElement(binding, _ssd("ParameterValues"))
    pset = etree.SubElement(values, _ssv("ParameterSet"), version="1.0", name=name)
    params = etree.SubElement(pset, _ssv("Parameters"))
    used = []
    for ssp_name, component, var, value in entries:
        kind, text = _parameter_value(component, var, value)
        p = etree.SubElement(params, _ssv("Parameter"), name=ssp_name)
        v = etree.SubElement(p, _ssv(kind), value=text)
        unit = _unit(var) if kind == "Real" else None
        if unit is not None:
            units.use(unit)
            v.set("unit", unit)
            if unit not in used:
                used.append(unit)
    if used:
        units.fill(etree.SubElement(pset, _ssv("Units")), used)
    return bindings


def build_ssd(
    scenario,
    plant_md,
    controller_md,
    plant_source: str,
    controller_source: str,
    binding: str = "system",
) -> bytes:
    """The SystemStructure.ssd document for the scenario (UTF-8 XML bytes)."""
    if binding not in ("system", "component"):
        raise ValueError(f"binding must be 'system' or 'component', not {binding!r}")
    plant_params = dict(_field(scenario, "plant", {}) or {})
    controller_params = dict(_field(scenario, "controller", {}) or {})
    plant_vars = _check_bindable(PLANT, plant_md, plant_params)
    controller_vars = _check_bindable(CONTROLLER, controller_md, controller_params)
    units = _Units(plant_md, controller_md)

    cvars = {v.name: v for v in controller_md.modelVariables}
    cycle_time = float(controller_params.get("cycle_time", cvars["cycle_time"].start))
    cycles = int(_field(scenario, "cycles", 1))
    step_size = float(_field(scenario, "step_size", 1e-5))
    name = str(_field(scenario, "name", "default"))

    root = etree.Element(_ssd("SystemStructureDescription"), nsmap=NSMAP, version="1.0", name=name)
    description = _field(scenario, "description", "")
    if description:
        root.set("description", description)
    root.set("generationTool", "em_mes.ssp (em_actuator / mes_controller)")

    system = etree.SubElement(
        root, _ssd("System"), name=SYSTEM,
        description="Electromagnetic actuator (plant) in closed loop with the multi-parametric "
                    "extremum-seeking auto-tuned input-output linearization controller",
    )
    sys_conns = etree.SubElement(system, _ssd("Connectors"))
    cyc = etree.SubElement(
        sys_conns, _ssd("Connector"), name=CYCLE, kind="input",
        description=f"Cycle counter: raised to k by the master on the communication step ending "
                    f"at t = k*cycle_time (cycle_time = {cycle_time!r} s); both components get this value",
    )
    etree.SubElement(cyc, _ssc("Integer"))

    if binding == "system":
        entries = [(f"{PLANT}.{k}", PLANT, plant_vars[k], v) for k, v in plant_params.items()]
        entries += [(f"{CONTROLLER}.{k}", CONTROLLER, controller_vars[k], v) for k, v in controller_params.items()]
        if entries:
            _parameter_set(system, f"{name}.parameters", entries, units)

    elements = etree.SubElement(system, _ssd("Elements"))
    for comp_name, md, source, params, variables in (
        (PLANT, plant_md, plant_source, plant_params, plant_vars),
        (CONTROLLER, controller_md, controller_source, controller_params, controller_vars),
    ):
        if md.coSimulation is None:
            raise ValueError(f"{source} has no Co-Simulation interface")
        comp = etree.SubElement(
            elements, _ssd("Component"), name=comp_name, type="application/x-fmu-sharedlibrary",
            source=source, implementation="CoSimulation",
        )
        if md.description:
            comp.set("description", md.description)
        _connectors(comp, md, units)
        if binding == "component" and params:
            _parameter_set(
                comp, f"{name}.{comp_name}",
                [(k, comp_name, variables[k], v) for k, v in params.items()], units,
            )

    # The connections, checked for matching types and units.
    kinds = {}
    for comp in elements:
        for c in comp.find(_ssd("Connectors")):
            t = c[0]
            kinds[(comp.get("name"), c.get("name"))] = (c.get("kind"), etree.QName(t).localname, t.get("unit"))
    kinds[(None, CYCLE)] = ("input", "Integer", None)
    conns = etree.SubElement(system, _ssd("Connections"))
    for start_el, start_c, end_el, end_c in connections():
        a, b = kinds[(start_el, start_c)], kinds[(end_el, end_c)]
        if a[1:] != b[1:]:
            raise ValueError(f"connection {start_el}.{start_c} -> {end_el}.{end_c}: {a[1:]} vs {b[1:]}")
        if b[0] != "input" or (start_el is not None and a[0] != "output"):
            raise ValueError(f"connection {start_el}.{start_c} -> {end_el}.{end_c}: kinds {a[0]} -> {b[0]}")
        attrs = {"startConnector": start_c, "endElement": end_el, "endConnector": end_c}
        if start_el is not None:
            attrs = {"startElement": start_el, **attrs}
        etree.SubElement(conns, _ssd("Connection"), attrs)

    if units.used:
        units.fill(etree.SubElement(root, _ssd("Units")), units.used)

    experiment = etree.SubElement(
        root, _ssd("DefaultExperiment"), startTime="0.0", stopTime=_double(cycles * cycle_time)
    )
    annotations = etree.SubElement(experiment, _ssd("Annotations"))
    annotation = etree.SubElement(annotations, _ssc("Annotation"), type=MASTER_ANNOTATION)
    master = etree.SubElement(
        annotation, f"{{{MASTER_NS}}}Master", nsmap={"m": MASTER_NS},
        algorithm="gauss-seidel", order=f"{PLANT} {CONTROLLER}", stepSize=_double(step_size),
        cycles=str(cycles), cycleTime=_double(cycle_time),
    )
    etree.SubElement(
        master, f"{{{MASTER_NS}}}CycleCounter", connector=CYCLE, period=_double(cycle_time),
        first="1", rule="set to k before the communication step that ends at k*period",
    )
    etree.SubElement(
        master, f"{{{MASTER_NS}}}InputDerivatives", startElement=CONTROLLER, startConnector="u",
        endElement=PLANT, endConnector="u", order="2",
    )
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssp(
    path,
    scenario,
    plant_fmu=None,
    controller_fmu=None,
    binding: str = "system",
    validate_schema: bool = True,
) -> Path:
    """Write the SSP of the scenario's loop to `path` and return the path.

    scenario: an em_mes Scenario (or any object / dict with name, description, step_size,
    cycles, plant, controller). binding: "system" (hierarchical names on the System) or
    "component" (bare names on each Component). validate_schema: check the SSD against the
    SSP 1.0 XSD bundled with fmpy before writing.
    """
    plant_fmu = Path(plant_fmu or paths.plant_fmu())
    controller_fmu = Path(controller_fmu or paths.controller_fmu())
    path = Path(path)
    plant_source = f"resources/{plant_fmu.name}"
    controller_source = f"resources/{controller_fmu.name}"
    if plant_source == controller_source:
        raise ValueError(f"both FMUs are named {plant_fmu.name}")
    xml = build_ssd(
        scenario,
        read_model_description(str(plant_fmu)),
        read_model_description(str(controller_fmu)),
        plant_source,
        controller_source,
        binding=binding,
    )
    if validate_schema:
        validate_xml(xml)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w") as z:
        z.writestr(zipfile.ZipInfo(SSD_ENTRY, (1980, 1, 1, 0, 0, 0)), xml, compress_type=zipfile.ZIP_DEFLATED)
        for fmu, source in ((plant_fmu, plant_source), (controller_fmu, controller_source)):
            info = zipfile.ZipInfo(source, (1980, 1, 1, 0, 0, 0))
            z.writestr(info, fmu.read_bytes(), compress_type=zipfile.ZIP_STORED)  # already a zip
    tmp.replace(path)
    return path


def _schema(name: str) -> etree.XMLSchema:
    import fmpy.ssp

    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / name))


def validate_xml(xml: bytes) -> None:
    """Validate an SSD against fmpy's bundled SystemStructureDescription.xsd (SSP 1.0, XSD 1.0)
    and every inline ssv:ParameterSet against SystemStructureParameterValues.xsd (the SSD
    schema admits inline parameter sets only as xs:any, so it does not check them itself)."""
    root = etree.fromstring(xml)
    errors = []
    ssd_schema = _schema("SystemStructureDescription.xsd")
    if not ssd_schema.validate(root):
        errors += [f"SSD line {e.line}: {e.message}" for e in ssd_schema.error_log]
    ssv_schema = _schema("SystemStructureParameterValues.xsd")
    for pset in root.iter(_ssv("ParameterSet")):
        doc = etree.fromstring(etree.tostring(pset))
        if not ssv_schema.validate(doc):
            errors += [f"ParameterSet {pset.get('name')!r}: {e.message}" for e in ssv_schema.error_log]
    if errors:
        raise ValueError("SSP schema validation failed:\n  " + "\n  ".join(errors))


def validate(path) -> None:
    """Validate the SystemStructure.ssd inside an .ssp file (see validate_xml)."""
    with zipfile.ZipFile(path) as z:
        validate_xml(z.read(SSD_ENTRY))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="em-mes ssp", description="Write the loop of a scenario as an SSP 1.0 file.")
    parser.add_argument("scenario", help="scenario JSON")
    parser.add_argument("-o", "--output", help="output .ssp (default: results/<name>.ssp)")
    parser.add_argument("--binding", choices=("system", "component"), default="system")
    parser.add_argument("--plant", default=None, help="the plant FMU (default: the project's)")
    parser.add_argument("--controller", default=None, help="the controller FMU")
    args = parser.parse_args(argv)
    scenario = Scenario.load(args.scenario)
    out = Path(args.output) if args.output else paths.results_dir() / f"{scenario.name}.ssp"
    write_ssp(out, scenario, args.plant, args.controller, binding=args.binding)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
