//! The FMI 3.0 modelDescription.xml and documentation/index.html, generated from the same
//! variable table and clocks as the binary serves (the FMI 2.0 generator is
//! `fmi2_slave::xml`; this one writes the FMI 3.0 schema, `schema/fmi3*.xsd` at tag v3.0.2).
//!
//! What differs from FMI 2.0: `instantiationToken` (a digest of the document, as the FMI 2.0
//! GUID is) instead of `guid`; one element per variable named by its type (`<Float64>`,
//! `<Int32>`, `<Boolean>`, `<String>` with its start as `<Start value=…/>`) and `<Clock>` for
//! the clocks (`intervalVariability="triggered"`); `derivative` and the dependency lists are
//! value references, not indices; `<ModelStructure>` lists `<Output>` and `<InitialUnknown>`
//! elements. Every Float64 has a unit: the table's, or "1" for a dimensionless one. No variable
//! of this project is clocked (`clocks=`): the plant's `resets` changes at the clock's events
//! and in fmi3DoStep (the Int32 `cycle` path), and a clocked variable can be neither got nor
//! set in Step Mode (`4_2_co-simulation_api.adoc:16`).
//!
//! A model that offers Model Exchange ([`Model::MODEL_EXCHANGE`], the FMUs that FMI 2.0 offers
//! as Model Exchange) gets `<ModelExchange>` before `<CoSimulation>`, one
//! `<ContinuousStateDerivative>` per derivative of the table (the `derivative` attribute names
//! its state), its states and derivatives among the `<InitialUnknown>`s
//! (`2_4_common_schema.adoc:1659-1670`), and one `<EventIndicator>` per event indicator, each a
//! Float64 variable the layer adds after `time` (`event_indicator_<k>`, local, continuous).
//! Without Model Exchange the outputs' dependencies keep only the inputs (the continuous states
//! are not exposed, and `<ContinuousStateDerivative>` "are ignored" in Co-Simulation without
//! directional derivatives, `2_4_common_schema.adoc:1646`).

use std::fmt::Write;

use fmi2_slave::model::{Model, ModelExchange, ModelInfo};
use fmi2_slave::units;
use fmi2_slave::variables::{Causality, Dependencies, Initial, Start, VarType, Variable, Vr};
use fmi2_slave::xml::escape;
use fmi2_slave::Clock;

use crate::instance::{event_indicator_name, LOG_CATEGORIES, TIME_NAME};

/// A float as xs:double, shortest representation that reads back exactly.
fn num(x: f64) -> String {
    format!("{x:?}")
}

/// 128-bit FNV-1a, two lanes, formatted as a UUID (the FMI 2.0 layer's GUID digest, with
/// other seeds so that the token of a model never equals its FMI 2.0 GUID).
fn digest_uuid(text: &str) -> String {
    let lane = |seed: u64| {
        let mut h: u64 = seed;
        for b in text.bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    };
    let a = lane(0xcbf2_9ce4_8422_2325 ^ 3);
    let b = lane(0x6c62_272e_07bb_0142 ^ 3);
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

/// The instantiation token: a digest of the modelDescription itself (without the token), so
/// that any change of the interface changes it and a binary refuses a modelDescription of
/// another build.
pub fn instantiation_token(
    info: &ModelInfo,
    clocks: &[Clock],
    me: Option<&ModelExchange>,
) -> String {
    digest_uuid(&render(info, clocks, me, "{TOKEN}"))
}

/// The FMI 3.0 modelDescription of a table, its clocks and its Model Exchange side (`None`:
/// Co-Simulation only).
pub fn model_description(info: &ModelInfo, clocks: &[Clock], me: Option<&ModelExchange>) -> String {
    render(info, clocks, me, &instantiation_token(info, clocks, me))
}

/// The FMI 3.0 modelDescription of a model type.
pub fn model_description_of<M: Model>() -> String {
    model_description(&M::INFO, M::CLOCKS, M::MODEL_EXCHANGE.as_ref())
}

/// The unit a Float64 is written with: the table's, or "1" (dimensionless).
fn unit_of(v: &Variable) -> &'static str {
    v.unit.unwrap_or("1")
}

fn used_units(info: &ModelInfo) -> Vec<&'static units::Unit> {
    // "s": the independent variable's.
    let mut list: Vec<&'static units::Unit> = units::find("s").into_iter().collect();
    for v in info.variables.iter().filter(|v| v.ty == VarType::Real) {
        if let Some(u) = units::find(unit_of(v)) {
            if !list.iter().any(|w| w.name == u.name) {
                list.push(u);
            }
        }
    }
    list.sort_by_key(|u| u.name);
    list
}

/// The FMI 3.0 element name of a table type.
pub fn element_name(ty: VarType) -> &'static str {
    match ty {
        VarType::Real => "Float64",
        VarType::Integer => "Int32",
        VarType::Boolean => "Boolean",
        VarType::String => "String",
    }
}

fn variable_xml(out: &mut String, v: &Variable) {
    let _ = write!(
        out,
        "    <{} name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
        element_name(v.ty),
        escape(v.name),
        v.vr,
        escape(v.description),
        v.causality.xml_name(),
        v.variability.xml_name()
    );
    if let Some(i) = v.initial {
        let _ = write!(out, " initial=\"{}\"", i.xml_name());
    }
    if v.ty == VarType::Real {
        let _ = write!(out, " unit=\"{}\"", escape(unit_of(v)));
    }
    let bound = |x: f64| {
        if v.ty == VarType::Integer {
            format!("{}", x as i64)
        } else {
            num(x)
        }
    };
    if let Some(m) = v.min {
        let _ = write!(out, " min=\"{}\"", bound(m));
    }
    if let Some(m) = v.max {
        let _ = write!(out, " max=\"{}\"", bound(m));
    }
    match v.start {
        Some(Start::Real(x)) => {
            let _ = write!(out, " start=\"{}\"", num(x));
        }
        Some(Start::Integer(x)) => {
            let _ = write!(out, " start=\"{x}\"");
        }
        Some(Start::Boolean(x)) => {
            let _ = write!(out, " start=\"{x}\"");
        }
        Some(Start::String(_)) | None => {}
    }
    if let Some(d) = v.derivative {
        let _ = write!(out, " derivative=\"{d}\"");
    }
    match v.start {
        Some(Start::String(s)) => {
            let _ = write!(
                out,
                ">\n      <Start value=\"{}\"/>\n    </String>\n",
                escape(s)
            );
        }
        _ => out.push_str("/>\n"),
    }
}

fn clock_xml(out: &mut String, c: &Clock) {
    let _ = writeln!(
        out,
        "    <Clock name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"discrete\" \
         canBeDeactivated=\"{}\" intervalVariability=\"triggered\"/>",
        escape(c.name),
        c.vr,
        escape(c.description),
        c.causality.xml_name(),
        c.can_be_deactivated
    );
}

/// A dependency list as value references, ascending.
fn vr_list(vrs: &[Vr]) -> String {
    let mut v = vrs.to_vec();
    v.sort_unstable();
    v.dedup();
    v.iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The knowns an output depends on at a communication point, as this modelDescription
/// declares them: its inputs. The knowns are inputs, continuous and discrete-time states,
/// parameters and the independent variable (`2_4_common_schema.adoc:1722-1731`); the table's
/// lists name inputs and, for the FMI 2.0 Model Exchange interface, continuous states. The
/// FMI 3.0 description is Co-Simulation and exposes no continuous state (no
/// `<ContinuousStateDerivative>`), so the states are left out and an output that is a state
/// (x, v, i) declares `dependencies=""`: it does not depend algebraically on any input.
fn cs_knowns(info: &ModelInfo, deps: &[Vr]) -> Vec<Vr> {
    deps.iter()
        .copied()
        .filter(|&d| {
            info.variable(d)
                .is_some_and(|v| v.causality == Causality::Input)
        })
        .collect()
}

/// The initial unknowns (`2_4_common_schema.adoc:1659-1670`): outputs with initial approx or
/// calculated, and calculated parameters (no continuous states are exposed in Co-Simulation,
/// and no variable is clocked).
pub fn initial_unknowns(info: &ModelInfo, me: bool) -> Vec<&'static Variable> {
    info.variables
        .iter()
        .filter(|v| {
            let calculated = matches!(v.initial, Some(Initial::Approx | Initial::Calculated));
            // Model Exchange: the continuous states and their derivatives too (b).
            let state_or_derivative = me
                && (v.derivative.is_some()
                    || info.variables.iter().any(|w| w.derivative == Some(v.vr)));
            ((v.causality == Causality::Output || state_or_derivative) && calculated)
                || v.causality == Causality::CalculatedParameter
        })
        .collect()
}

fn render(info: &ModelInfo, clocks: &[Clock], me: Option<&ModelExchange>, token: &str) -> String {
    let mut out = String::new();
    let caps = info.capabilities;
    let de = info.default_experiment;
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        out,
        "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{}\" instantiationToken=\"{}\" description=\"{}\" \
         author=\"{}\" version=\"{}\" generationTool=\"fmi3-slave {}\" variableNamingConvention=\"flat\">",
        escape(info.model_name),
        token,
        escape(info.description),
        escape(info.author),
        escape(info.version),
        env!("CARGO_PKG_VERSION"),
    );
    if me.is_some() {
        let _ = writeln!(
            out,
            "  <ModelExchange modelIdentifier=\"{}\" canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" \
             providesDirectionalDerivatives=\"false\" providesAdjointDerivatives=\"false\" \
             providesPerElementDependencies=\"false\" needsCompletedIntegratorStep=\"true\" \
             providesEvaluateDiscreteStates=\"false\"/>",
            escape(info.model_identifier)
        );
    }
    let _ = writeln!(
        out,
        "  <CoSimulation modelIdentifier=\"{}\" canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" \
         providesDirectionalDerivatives=\"false\" providesAdjointDerivatives=\"false\" \
         providesPerElementDependencies=\"false\" canHandleVariableCommunicationStepSize=\"true\" \
         maxOutputDerivativeOrder=\"{}\" providesIntermediateUpdate=\"false\" mightReturnEarlyFromDoStep=\"false\" \
         canReturnEarlyAfterIntermediateUpdate=\"false\" hasEventMode=\"true\" providesEvaluateDiscreteStates=\"false\"/>",
        escape(info.model_identifier),
        caps.max_output_derivative_order
    );
    out.push_str("  <UnitDefinitions>\n");
    for u in used_units(info) {
        let _ = write!(
            out,
            "    <Unit name=\"{}\">\n      <BaseUnit",
            escape(u.name)
        );
        for (name, e) in [
            ("kg", u.kg),
            ("m", u.m),
            ("s", u.s),
            ("A", u.a),
            ("rad", u.rad),
        ] {
            if e != 0 {
                let _ = write!(out, " {name}=\"{e}\"");
            }
        }
        out.push_str("/>\n    </Unit>\n");
    }
    out.push_str("  </UnitDefinitions>\n");
    out.push_str("  <LogCategories>\n");
    for (name, desc) in LOG_CATEGORIES.iter().chain(info.extra_log_categories) {
        let _ = writeln!(
            out,
            "    <Category name=\"{}\" description=\"{}\"/>",
            escape(name),
            escape(desc)
        );
    }
    out.push_str("  </LogCategories>\n");
    let _ = writeln!(
        out,
        "  <DefaultExperiment startTime=\"{}\" stopTime=\"{}\" tolerance=\"{}\" stepSize=\"{}\"/>",
        num(de.start_time),
        num(de.stop_time),
        num(de.tolerance),
        num(de.step_size)
    );
    out.push_str("  <ModelVariables>\n");
    for v in info.variables {
        variable_xml(&mut out, v);
    }
    for c in clocks {
        clock_xml(&mut out, c);
    }
    // The independent variable (`2_4_common_schema.adoc:974-978`), after the clocks.
    let _ = writeln!(
        out,
        "    <Float64 name=\"{TIME_NAME}\" valueReference=\"{}\" description=\"Simulation time\" causality=\"independent\" \
         variability=\"continuous\" unit=\"s\"/>",
        info.variables.len() + clocks.len()
    );
    // The event indicators as variables, after `time`.
    let n_indicators = me.map_or(0, |m| m.event_indicators);
    let first_indicator = info.variables.len() + clocks.len() + 1;
    for k in 0..n_indicators {
        let _ = writeln!(
            out,
            "    <Float64 name=\"{}\" valueReference=\"{}\" description=\"Model Exchange event indicator {k}: its \
             sign change is a state event (fmi3GetEventIndicators)\" causality=\"local\" variability=\"continuous\" \
             initial=\"calculated\" unit=\"1\"/>",
            event_indicator_name(k),
            first_indicator + k
        );
    }
    out.push_str("  </ModelVariables>\n  <ModelStructure>\n");
    for v in info
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Output)
    {
        let mut deps = match (v.dependencies, me) {
            (Dependencies::None, _) => vec![],
            // Model Exchange exposes the continuous states: the table's lists as they are
            // (inputs and states, as in the FMI 2.0 description).
            (Dependencies::On(d), Some(_)) => d.to_vec(),
            (Dependencies::On(d), None) => cs_knowns(info, d),
        };
        // In Event Mode an output follows the input clocks set (the event of
        // `Model::clock_event` may change any output): every input clock is a known it
        // depends on (`2_4_common_schema.adoc:1721`, "also the dependencies ... on their
        // clocks").
        deps.extend(
            clocks
                .iter()
                .filter(|c| c.causality == Causality::Input)
                .map(|c| c.vr),
        );
        let deps = vr_list(&deps);
        let _ = writeln!(
            out,
            "    <Output valueReference=\"{}\" dependencies=\"{deps}\"/>",
            v.vr
        );
    }
    // The output clocks are outputs too ("every variable with causality = output must be
    // listed", `2_4_common_schema.adoc:1628`), after the variables in value reference order.
    // A tick of ours is the FMU's own, at a time: it depends on the independent variable
    // (a known, `2_4:1722-1731`) and on the input clocks (`2_4:1631`).
    let time_vr = info.variables.len() + clocks.len();
    for c in clocks.iter().filter(|c| c.causality == Causality::Output) {
        let mut deps: Vec<Vr> = clocks
            .iter()
            .filter(|c| c.causality == Causality::Input)
            .map(|c| c.vr)
            .collect();
        deps.push(time_vr as Vr);
        let _ = writeln!(
            out,
            "    <Output valueReference=\"{}\" dependencies=\"{}\"/>",
            c.vr,
            vr_list(&deps)
        );
    }
    if me.is_some() {
        for v in info.variables.iter().filter(|v| v.derivative.is_some()) {
            let deps = match v.dependencies {
                Dependencies::None => String::new(),
                Dependencies::On(d) => vr_list(d),
            };
            let _ = writeln!(
                out,
                "    <ContinuousStateDerivative valueReference=\"{}\" dependencies=\"{deps}\"/>",
                v.vr
            );
        }
    }
    for v in initial_unknowns(info, me.is_some()) {
        match v.initial_dependencies {
            Some(d) => {
                let _ = writeln!(
                    out,
                    "    <InitialUnknown valueReference=\"{}\" dependencies=\"{}\"/>",
                    v.vr,
                    vr_list(d)
                );
            }
            None => {
                let _ = writeln!(out, "    <InitialUnknown valueReference=\"{}\"/>", v.vr);
            }
        }
    }
    // The output clocks among the initial unknowns too: fmpy 0.3.32's validation expects
    // every output there (`2_4:1659-1670` lists outputs "with initial = approx or calculated",
    // which a Clock has no attribute for). In Initialization Mode a clock of ours is inactive
    // whatever the knowns, so it depends on none.
    for c in clocks.iter().filter(|c| c.causality == Causality::Output) {
        let _ = writeln!(
            out,
            "    <InitialUnknown valueReference=\"{}\" dependencies=\"\"/>",
            c.vr
        );
    }
    for k in 0..n_indicators {
        let _ = writeln!(
            out,
            "    <EventIndicator valueReference=\"{}\"/>",
            first_indicator + k
        );
    }
    out.push_str("  </ModelStructure>\n</fmiModelDescription>\n");
    out
}

/// `documentation/index.html` of the FMI 3.0 FMU: the FMI 2.0 page of the same table with
/// the interface named FMI 3.0, the Float64 and Int32 type names, the clocks and the
/// independent variable.
pub fn documentation_html_of<M: Model>() -> String {
    let info = &M::INFO;
    let me = M::MODEL_EXCHANGE.is_some();
    let page = fmi2_slave::xml::documentation_html_me(info, me);
    let interfaces = if me {
        "Model Exchange and Co-Simulation"
    } else {
        "Co-Simulation"
    };
    let title = format!("({}, FMI 2.0 {interfaces})", escape(info.model_identifier));
    let page = page.replace(
        &title,
        &format!("({}, FMI 3.0 {interfaces})", escape(info.model_identifier)),
    );
    let mut page = page
        .replace("<td>Real</td>", "<td>Float64</td>")
        .replace("<td>Integer</td>", "<td>Int32</td>");
    let mut clocks = String::new();
    if !M::CLOCKS.is_empty() {
        clocks.push_str(
            "<h2>Clocks</h2>\n<table>\n<tr><th>name</th><th>value reference</th><th>causality</th>\
             <th>interval</th><th>description</th></tr>\n",
        );
        for c in M::CLOCKS {
            let _ = writeln!(
                clocks,
                "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>triggered</td><td>{}</td></tr>",
                escape(c.name),
                c.vr,
                c.causality.xml_name(),
                escape(c.description)
            );
        }
        clocks.push_str("</table>\n");
    }
    let _ = writeln!(
        clocks,
        "<h2>Independent variable</h2>\n<p><code>{TIME_NAME}</code> (value reference {}, Float64, s): the \
         simulation time, got with fmi3GetFloat64, never set.</p>",
        info.variables.len() + M::CLOCKS.len()
    );
    let n = fmi2_slave::me::ni::<M>();
    if n > 0 {
        let _ = writeln!(
            clocks,
            "<h2>Event indicators</h2>\n<p>Model Exchange: {n} event indicator(s), also the Float64 variables \
             <code>event_indicator_0</code>… (value references from {}; read with fmi3GetEventIndicators or \
             fmi3GetFloat64).</p>",
            info.variables.len() + M::CLOCKS.len() + 1
        );
    }
    if let Some(i) = page.rfind("</body>") {
        page.insert_str(i, &clocks);
    }
    page
}
