//! The FMI 3.0 modelDescription.xml as the native master needs it, read with `xmlparser` (the
//! tokenizer under fmi-schema's hard-xml; fmi-schema 0.8's FMI 3.0 types refuse our
//! standard-conforming XML: docs/fmi3.md, *What remains*).
//!
//! Read: `fmiVersion` (3.x), `instantiationToken`, `generationTool`, `<CoSimulation
//! modelIdentifier hasEventMode canGetAndSetFMUState>`, `<ModelExchange modelIdentifier>` and the
//! numbers of `<ContinuousStateDerivative>`s and `<EventIndicator>`s of `<ModelStructure>` (the
//! continuous states and event indicators of Model Exchange), the `<LogCategories>` names, and every
//! variable of `<ModelVariables>` with its name, value reference, type, causality, variability
//! and scalar start. Skipped as this master does not use them: units and types, the default
//! experiment, the rest of the model structure, annotations, a `<String>`'s `<Start>` and `<Alias>`es.
//! Refused with a message naming the FMU and the element: another fmiVersion, no
//! instantiationToken, no `<CoSimulation>` or no modelIdentifier, a variable type other than
//! Float64, Int32, Boolean, String and Clock (this master exchanges no other), an array
//! variable (`<Dimension>`), a missing or malformed name, value reference or start, and a name
//! or value reference given twice.

use std::collections::HashSet;

use fmi2_slave::VarType;
use xmlparser::{ElementEnd, Token, Tokenizer};

use super::library::Var;

/// An FMI 3.0 clock variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Clock {
    pub name: String,
    pub vr: u32,
    /// "input", "output", "local"
    pub causality: String,
}

/// What the native master reads of an FMI 3.0 modelDescription.
#[derive(Clone, Debug)]
pub struct Description {
    pub fmi_version: String,
    pub instantiation_token: String,
    pub generation_tool: String,
    /// Of `<CoSimulation>`.
    pub model_identifier: String,
    pub has_event_mode: bool,
    pub can_get_and_set_fmu_state: bool,
    pub log_categories: Vec<String>,
    /// The Float64, Int32, Boolean and String variables, in document order.
    pub variables: Vec<Var>,
    pub clocks: Vec<Clock>,
    /// `<ModelExchange modelIdentifier>` if declared, and the `<ContinuousStateDerivative>`s
    /// and `<EventIndicator>`s of `<ModelStructure>` (FMI 3.0 has no count attributes: the
    /// number of continuous states and of event indicators).
    pub model_exchange: Option<String>,
    pub continuous_states: usize,
    pub event_indicators: usize,
}

/// The variable types this master exchanges, with their FMI 2.0 names in the shared table.
fn var_type(element: &str) -> Option<VarType> {
    match element {
        "Float64" => Some(VarType::Real),
        "Int32" => Some(VarType::Integer),
        "Boolean" => Some(VarType::Boolean),
        "String" => Some(VarType::String),
        _ => None,
    }
}

/// The other variable elements of FMI 3.0 (`fmi3Variable.xsd`): refused by name.
const OTHER_TYPES: [&str; 11] = [
    "Float32",
    "Int8",
    "UInt8",
    "Int16",
    "UInt16",
    "UInt32",
    "Int64",
    "UInt64",
    "Binary",
    "Enumeration",
    "Dimension",
];

/// The predefined entities and character references of an attribute value.
fn unescape(raw: &str) -> Result<String, String> {
    if !raw.contains('&') {
        return Ok(raw.to_string());
    }
    let mut out = String::with_capacity(raw.len());
    let mut rest = raw;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let end = rest[i..]
            .find(';')
            .ok_or_else(|| format!("an unterminated entity in \"{raw}\""))?;
        let entity = &rest[i + 1..i + end];
        let c = match entity {
            "lt" => '<',
            "gt" => '>',
            "amp" => '&',
            "quot" => '"',
            "apos" => '\'',
            _ => {
                let code = if let Some(hex) = entity.strip_prefix("#x") {
                    u32::from_str_radix(hex, 16).ok()
                } else if let Some(dec) = entity.strip_prefix('#') {
                    dec.parse().ok()
                } else {
                    None
                };
                code.and_then(char::from_u32)
                    .ok_or_else(|| format!("the unknown entity &{entity}; in \"{raw}\""))?
            }
        };
        out.push(c);
        rest = &rest[i + end + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

/// The attributes of the element being read.
#[derive(Default)]
struct Element {
    name: String,
    attributes: Vec<(String, String)>,
}

impl Element {
    fn get(&self, name: &str) -> Option<&str> {
        self.attributes
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// Where the reader is, by the element path from the root.
fn path_of(stack: &[String]) -> String {
    stack.join("/")
}

/// Read an FMI 3.0 modelDescription; `fmu` names the FMU in the errors.
pub fn parse(xml: &str, fmu: &str) -> Result<Description, String> {
    let refuse = |what: String| format!("{fmu}: modelDescription.xml: {what}");
    let mut d = Description {
        fmi_version: String::new(),
        instantiation_token: String::new(),
        generation_tool: String::new(),
        model_identifier: String::new(),
        has_event_mode: false,
        can_get_and_set_fmu_state: false,
        log_categories: Vec::new(),
        variables: Vec::new(),
        clocks: Vec::new(),
        model_exchange: None,
        continuous_states: 0,
        event_indicators: 0,
    };
    let mut root_seen = false;
    let mut co_simulation = false;
    // The open elements (local names) and the one whose start tag is being read.
    let mut stack: Vec<String> = Vec::new();
    let mut current: Option<Element> = None;
    for token in Tokenizer::from(xml) {
        let token = token.map_err(|e| refuse(format!("not well-formed XML: {e}")))?;
        match token {
            Token::ElementStart { local, .. } => {
                let name = local.as_str().to_string();
                if stack.is_empty() && root_seen {
                    return Err(refuse(format!("a second root element <{name}>")));
                }
                current = Some(Element {
                    name,
                    attributes: Vec::new(),
                });
            }
            Token::Attribute { local, value, .. } => {
                let e = current
                    .as_mut()
                    .ok_or_else(|| refuse("an attribute outside a start tag".into()))?;
                let v = unescape(value.as_str()).map_err(|m| {
                    refuse(format!("<{}> attribute {}: {m}", e.name, local.as_str()))
                })?;
                e.attributes.push((local.as_str().to_string(), v));
            }
            Token::ElementEnd { end, .. } => match end {
                ElementEnd::Open | ElementEnd::Empty => {
                    let e = current
                        .take()
                        .ok_or_else(|| refuse("an end of a start tag without one".into()))?;
                    element(&mut d, &stack, &e, &mut co_simulation).map_err(refuse)?;
                    if stack.is_empty() {
                        root_seen = true;
                    }
                    if matches!(end, ElementEnd::Open) {
                        stack.push(e.name);
                    }
                }
                ElementEnd::Close(_, local) => {
                    if stack.pop().as_deref() != Some(local.as_str()) {
                        return Err(refuse(format!("a misplaced </{}>", local.as_str())));
                    }
                }
            },
            _ => {}
        }
    }
    if !root_seen {
        return Err(refuse("no <fmiModelDescription> element".into()));
    }
    if !stack.is_empty() {
        return Err(refuse(format!("<{}> is not closed", path_of(&stack))));
    }
    if !co_simulation {
        return Err(refuse(
            "no <CoSimulation> element: this master runs FMI 3.0 Co-Simulation".into(),
        ));
    }
    let mut names = HashSet::new();
    let mut vrs = HashSet::new();
    let all = d
        .variables
        .iter()
        .map(|v| (&v.name, v.vr))
        .chain(d.clocks.iter().map(|c| (&c.name, c.vr)));
    for (name, vr) in all {
        if !names.insert(name.clone()) {
            return Err(refuse(format!("two variables are named '{name}'")));
        }
        if !vrs.insert(vr) {
            return Err(refuse(format!(
                "valueReference {vr} is given twice (again for '{name}')"
            )));
        }
    }
    Ok(d)
}

/// One start tag `e` read in full, under the open elements `stack`.
fn element(
    d: &mut Description,
    stack: &[String],
    e: &Element,
    co_simulation: &mut bool,
) -> Result<(), String> {
    let parent = stack.last().map(String::as_str);
    let inside = |name: &str| stack.iter().any(|s| s == name);
    match (stack.len(), parent, e.name.as_str()) {
        (0, _, "fmiModelDescription") => {
            let version = e
                .get("fmiVersion")
                .ok_or("<fmiModelDescription> has no fmiVersion")?;
            if !version.starts_with("3.") {
                return Err(format!(
                    "<fmiModelDescription fmiVersion=\"{version}\">: this importer reads FMI 3.0 \
                     (an FMI 2.0 FMU runs with --fmi 2)"
                ));
            }
            d.fmi_version = version.to_string();
            d.instantiation_token = e
                .get("instantiationToken")
                .ok_or("<fmiModelDescription> has no instantiationToken")?
                .to_string();
            d.generation_tool = e.get("generationTool").unwrap_or_default().to_string();
        }
        (0, _, other) => {
            return Err(format!(
                "the root element is <{other}>, not <fmiModelDescription>"
            ))
        }
        (1, _, "CoSimulation") => {
            *co_simulation = true;
            d.model_identifier = e
                .get("modelIdentifier")
                .filter(|s| !s.is_empty())
                .ok_or("<CoSimulation> has no modelIdentifier")?
                .to_string();
            d.has_event_mode = boolean(e, "hasEventMode")?;
            d.can_get_and_set_fmu_state = boolean(e, "canGetAndSetFMUState")?;
        }
        (1, _, "ModelExchange") => {
            d.model_exchange = Some(
                e.get("modelIdentifier")
                    .filter(|s| !s.is_empty())
                    .ok_or("<ModelExchange> has no modelIdentifier")?
                    .to_string(),
            );
        }
        (2, Some("ModelStructure"), "ContinuousStateDerivative") => d.continuous_states += 1,
        (2, Some("ModelStructure"), "EventIndicator") => d.event_indicators += 1,
        (2, Some("LogCategories"), "Category") => {
            let name = e
                .get("name")
                .ok_or("<LogCategories><Category> has no name")?;
            d.log_categories.push(name.to_string());
        }
        (2, Some("ModelVariables"), "Clock") => {
            let (name, vr) = name_and_vr(e)?;
            d.clocks.push(Clock {
                name,
                vr,
                causality: e.get("causality").unwrap_or("local").to_string(),
            });
        }
        (2, Some("ModelVariables"), ty) => {
            let Some(var_ty) = var_type(ty) else {
                let what = if OTHER_TYPES.contains(&ty) {
                    "a variable type this master does not exchange"
                } else {
                    "not an FMI 3.0 variable element"
                };
                return Err(format!(
                    "<ModelVariables><{ty} name=\"{}\">: {what} (it reads Float64, Int32, Boolean, \
                     String and Clock)",
                    e.get("name").unwrap_or("?")
                ));
            };
            let (name, vr) = name_and_vr(e)?;
            let start = match (var_ty, e.get("start")) {
                (_, None) | (VarType::String, _) => None,
                (VarType::Real, Some(s)) => Some(s.trim().parse::<f64>().ok()),
                (VarType::Integer, Some(s)) => Some(s.trim().parse::<i32>().ok().map(f64::from)),
                (VarType::Boolean, Some(s)) => Some(match s.trim() {
                    "true" | "1" => Some(1.0),
                    "false" | "0" => Some(0.0),
                    _ => None,
                }),
            };
            let start = match start {
                None => None,
                Some(Some(x)) => Some(x),
                Some(None) => {
                    return Err(format!(
                        "<{ty} name=\"{name}\" start=\"{}\">: not one {ty} value",
                        e.get("start").unwrap_or_default()
                    ))
                }
            };
            // The default variability is continuous for the float types, discrete otherwise
            // (FMI 3.0 2_4_common_schema.adoc, variability).
            let default = if var_ty == VarType::Real {
                "continuous"
            } else {
                "discrete"
            };
            d.variables.push(Var {
                name,
                vr,
                ty: var_ty,
                causality: e.get("causality").unwrap_or("local").to_string(),
                variability: e.get("variability").unwrap_or(default).to_string(),
                start,
            });
        }
        (3, Some("Float64" | "Int32" | "Boolean" | "String" | "Clock"), "Dimension")
            if inside("ModelVariables") =>
        {
            return Err(format!(
                "<ModelVariables><{}> with a <Dimension>: array variables are not read by this master",
                parent.unwrap_or_default()
            ));
        }
        // Everything else (units, types, the default experiment, the model structure,
        // annotations, <Start> of a String, <Alias>) is not needed to run the FMU.
        _ => {}
    }
    Ok(())
}

fn name_and_vr(e: &Element) -> Result<(String, u32), String> {
    let name = e
        .get("name")
        .filter(|s| !s.is_empty())
        .ok_or_else(|| format!("a <{}> without a name", e.name))?;
    let vr = e
        .get("valueReference")
        .ok_or_else(|| format!("<{} name=\"{name}\"> has no valueReference", e.name))?;
    let vr = vr.trim().parse::<u32>().map_err(|_| {
        format!(
            "<{} name=\"{name}\" valueReference=\"{vr}\">: not a value reference",
            e.name
        )
    })?;
    Ok((name.to_string(), vr))
}

/// An xs:boolean attribute, false when absent.
fn boolean(e: &Element, name: &str) -> Result<bool, String> {
    match e.get(name).map(str::trim) {
        None | Some("false") | Some("0") => Ok(false),
        Some("true") | Some("1") => Ok(true),
        Some(other) => Err(format!("<{} {name}=\"{other}\">: not a boolean", e.name)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="m" instantiationToken="{t&amp;1}" generationTool="g">
  <CoSimulation modelIdentifier="m" hasEventMode="true" canGetAndSetFMUState="true"/>
  <UnitDefinitions><Unit name="A"><BaseUnit A="1"/></Unit></UnitDefinitions>
  <LogCategories><Category name="logStatusError"/></LogCategories>
  <ModelVariables>
"#;
    const TAIL: &str = "  </ModelVariables>\n  <ModelStructure><Output valueReference=\"0\"/></ModelStructure>\n</fmiModelDescription>\n";

    fn md(vars: &str) -> Result<Description, String> {
        parse(&format!("{HEAD}{vars}{TAIL}"), "m.fmu")
    }

    #[test]
    fn reads_the_variables_the_clocks_and_the_interface() {
        let d = md(r#"<Float64 name="x" valueReference="0" causality="output" unit="A"/>
<Int32 name="cycle" valueReference="1" causality="input" start="0"/>
<Boolean name="on" valueReference="2" causality="parameter" variability="fixed" start="true"/>
<String name="s" valueReference="3" causality="parameter" variability="fixed"><Start value="a"/></String>
<Clock name="reset" valueReference="4" causality="input" intervalVariability="triggered"/>
<Float64 name="time" valueReference="5" causality="independent"/>
"#)
        .unwrap();
        assert_eq!(d.instantiation_token, "{t&1}");
        assert_eq!((d.model_identifier.as_str(), d.has_event_mode), ("m", true));
        assert!(d.can_get_and_set_fmu_state);
        assert_eq!(d.log_categories, ["logStatusError"]);
        let v: Vec<_> = d
            .variables
            .iter()
            .map(|v| (v.name.as_str(), v.vr, v.ty, v.variability.as_str(), v.start))
            .collect();
        assert_eq!(
            v,
            [
                ("x", 0, VarType::Real, "continuous", None),
                ("cycle", 1, VarType::Integer, "discrete", Some(0.0)),
                ("on", 2, VarType::Boolean, "fixed", Some(1.0)),
                ("s", 3, VarType::String, "fixed", None),
                ("time", 5, VarType::Real, "continuous", None),
            ]
        );
        assert_eq!(
            d.clocks,
            [Clock {
                name: "reset".into(),
                vr: 4,
                causality: "input".into()
            }]
        );
    }

    /// The three FMUs' generated FMI 3.0 modelDescriptions (what `fmu-pack` packages) read
    /// back: every variable of the table with its value reference, type, causality and
    /// variability, the clocks, the independent `time`, the interface and the categories.
    #[test]
    fn reads_the_project_fmus_as_their_tables_say() {
        for fmu in crate::FMUS3 {
            let info = fmu.info;
            let d = parse(&fmu.model_description(), info.model_identifier).unwrap();
            assert_eq!(d.fmi_version, "3.0");
            assert_eq!(d.model_identifier, info.model_identifier);
            assert!(
                d.instantiation_token.starts_with('{'),
                "{}",
                d.instantiation_token
            );
            assert!(d.has_event_mode && d.can_get_and_set_fmu_state);
            for c in ["logStatusError", "logStatusWarning"] {
                assert!(d.log_categories.iter().any(|d| d == c), "{c}");
            }
            // The table's variables, then `time`, then (Model Exchange) one variable per event
            // indicator, which the layer adds after `time`.
            let indicators = fmu.model_exchange.map_or(0, |me| me.event_indicators);
            assert_eq!(d.variables.len(), info.variables.len() + 1 + indicators);
            for (v, t) in d.variables.iter().zip(info.variables) {
                assert_eq!((v.name.as_str(), v.vr, v.ty), (t.name, t.vr, t.ty));
                assert_eq!(v.causality, t.causality.xml_name(), "{}", t.name);
                assert_eq!(v.variability, t.variability.xml_name(), "{}", t.name);
            }
            let time = &d.variables[info.variables.len()];
            assert_eq!(
                (time.name.as_str(), time.causality.as_str()),
                ("time", "independent")
            );
            for (k, v) in d.variables[info.variables.len() + 1..].iter().enumerate() {
                assert_eq!(v.name, fmi3_slave::instance::event_indicator_name(k));
                assert_eq!((v.ty, v.causality.as_str()), (VarType::Real, "local"));
            }
            let clocks: Vec<_> = fmu
                .clocks
                .iter()
                .map(|c| Clock {
                    name: c.name.into(),
                    vr: c.vr,
                    causality: c.causality.xml_name().into(),
                })
                .collect();
            assert_eq!(d.clocks, clocks);
            // Model Exchange: the states are the table's derivatives, the indicators its own.
            let states = info
                .variables
                .iter()
                .filter(|v| v.derivative.is_some())
                .count();
            assert_eq!(d.model_exchange.is_some(), fmu.model_exchange.is_some());
            if d.model_exchange.is_some() {
                assert_eq!(d.model_exchange.as_deref(), Some(info.model_identifier));
                assert_eq!(
                    (d.continuous_states, d.event_indicators),
                    (states, indicators)
                );
            }
        }
        // The plant: 3 states (x, v, i) and the gap's event indicator.
        let plant = parse(&crate::FMUS3[0].model_description(), "plant").unwrap();
        assert_eq!((plant.continuous_states, plant.event_indicators), (3, 1));
        // The plant's boundary clock, which --plant-clock raises.
        assert_eq!(plant.clocks[0].name, cosim::CYCLE_RESET);
        assert_eq!(plant.clocks[0].causality, "input");
    }

    #[test]
    fn refuses_what_it_cannot_run_naming_the_fmu_and_the_element() {
        let refused = |xml: String, needle: &str| {
            let e = parse(&xml, "m.fmu").unwrap_err();
            assert!(e.starts_with("m.fmu: modelDescription.xml: "), "{e}");
            assert!(e.contains(needle), "{e} lacks {needle}");
        };
        let ok = format!("{HEAD}{TAIL}");
        assert!(parse(&ok, "m.fmu").is_ok());
        refused(
            ok.replace("fmiVersion=\"3.0\"", "fmiVersion=\"2.0\""),
            "fmiVersion=\"2.0\"",
        );
        refused(
            ok.replace(" instantiationToken=\"{t&amp;1}\"", ""),
            "no instantiationToken",
        );
        refused(
            ok.replace(
                "<CoSimulation modelIdentifier=\"m\"",
                "<ModelExchange modelIdentifier=\"m\"",
            ),
            "no <CoSimulation>",
        );
        refused(
            ok.replace("<CoSimulation modelIdentifier=\"m\"", "<CoSimulation"),
            "<CoSimulation> has no modelIdentifier",
        );
        let var = |v: &str| format!("{HEAD}{v}\n{TAIL}");
        refused(
            var(r#"<Float32 name="f" valueReference="0"/>"#),
            "<Float32 name=\"f\">: a variable type",
        );
        refused(
            var(r#"<Float64 name="a" valueReference="0"><Dimension start="2"/></Float64>"#),
            "<Float64> with a <Dimension>",
        );
        refused(var(r#"<Float64 name="a"/>"#), "has no valueReference");
        refused(
            var(r#"<Int32 name="n" valueReference="0" start="1.5"/>"#),
            "start=\"1.5\">: not one Int32",
        );
        refused(
            var(r#"<Float64 name="a" valueReference="0"/><Int32 name="b" valueReference="0"/>"#),
            "valueReference 0 is given twice",
        );
        refused(
            var(r#"<Float64 name="a" valueReference="0"/><Clock name="a" valueReference="1"/>"#),
            "two variables are named 'a'",
        );
        refused(
            ok.replace("</ModelVariables>", "</ModelVariable>"),
            "a misplaced </ModelVariable>",
        );
        refused(
            ok.replace("</fmiModelDescription>", ""),
            "<fmiModelDescription> is not closed",
        );
        refused(
            ok.replace("</ModelVariables>", ""),
            "<ModelVariables><ModelStructure name=\"?\">: not an FMI 3.0 variable element",
        );
        refused(
            ok.replace("hasEventMode=\"true\"", "hasEventMode=\"yes\""),
            "not a boolean",
        );
    }
}
