//! The FMI 3.0 modelDescription.xml generated from the plant's table (`fmi3_slave::xml`): its
//! structure element by element, the instantiation token as the document's digest and the one
//! the binary accepts, and the independent variable `time` the layer adds.

use fmi2_slave::Model;
use fmi3_slave::instance::{time_vr, TIME_NAME};
use fmi3_slave::xml::{instantiation_token, model_description, model_description_of};
use fmi3_slave::{Instance, Refused};
use fmu_plant::{vr, Plant, CYCLE_RESET};

use crate::messages::Sink;

/// The value of attribute `name` in the element starting at `element` of `xml`.
fn attr<'a>(element: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let start = element.find(&key)? + key.len();
    let len = element[start..].find('"')?;
    Some(&element[start..start + len])
}

/// The elements `<tag .../>` of the document (one per line, as the generator writes them).
fn elements<'a>(xml: &'a str, tag: &str) -> Vec<&'a str> {
    let open = format!("<{tag} ");
    xml.lines()
        .map(str::trim)
        .filter(|l| l.starts_with(&open))
        .collect()
}

#[test]
fn every_variable_clock_and_unit_of_the_table_is_declared() {
    let xml = model_description_of::<Plant>();
    assert!(xml.contains("<fmiModelDescription fmiVersion=\"3.0\" modelName=\"em_actuator\""));
    let units: Vec<&str> = elements(&xml, "Unit")
        .iter()
        .filter_map(|u| attr(u, "name"))
        .collect();
    let floats = elements(&xml, "Float64");
    // The table's Float64 variables, the independent variable and the event indicator.
    let n_real = Plant::INFO
        .variables
        .iter()
        .filter(|v| v.ty == fmi2_slave::VarType::Real)
        .count();
    assert_eq!(floats.len(), n_real + 2);
    for f in &floats {
        let unit = attr(f, "unit").unwrap_or_else(|| panic!("no unit: {f}"));
        assert!(units.contains(&unit), "unit {unit} not declared: {f}");
    }
    for v in Plant::INFO.variables {
        let line = xml
            .lines()
            .find(|l| l.contains(&format!(" name=\"{}\" valueReference=\"{}\"", v.name, v.vr)))
            .unwrap_or_else(|| panic!("{} missing", v.name));
        assert_eq!(attr(line, "causality"), Some(v.causality.xml_name()));
        if let Some(u) = v.unit {
            assert_eq!(attr(line, "unit"), Some(u), "{}", v.name);
        }
    }
    let clocks = elements(&xml, "Clock");
    assert_eq!(clocks.len(), 1);
    assert_eq!(
        attr(clocks[0], "valueReference"),
        Some(CYCLE_RESET.to_string().as_str())
    );
    assert_eq!(attr(clocks[0], "intervalVariability"), Some("triggered"));
    assert_eq!(attr(clocks[0], "causality"), Some("input"));
    let time = floats
        .iter()
        .find(|f| attr(f, "name") == Some(TIME_NAME))
        .expect("the independent variable");
    assert_eq!(attr(time, "causality"), Some("independent"));
    assert_eq!(
        attr(time, "valueReference"),
        Some(time_vr::<Plant>().to_string().as_str())
    );
    assert_eq!(attr(time, "start"), None, "2_4_common_schema.adoc:976");
    // Strings carry their start as an element, not an attribute (fmi3Variable.xsd).
    assert!(elements(&xml, "String")
        .iter()
        .all(|s| attr(s, "start").is_none()));
}

#[test]
fn the_model_structure_lists_outputs_and_initial_unknowns_by_value_reference() {
    let xml = model_description_of::<Plant>();
    let outputs = elements(&xml, "Output");
    let expected: Vec<String> = [vr::X, vr::V, vr::ACC, vr::I, vr::MAGNETIC_FORCE, vr::RESETS]
        .iter()
        .map(|v| v.to_string())
        .collect();
    let got: Vec<&str> = outputs
        .iter()
        .filter_map(|o| attr(o, "valueReference"))
        .collect();
    assert_eq!(got, expected);
    // No output depends algebraically on an input; the states (x, v, i, exposed by Model
    // Exchange) are knowns as in FMI 2.0; every output follows the clock in Event Mode.
    let c = CYCLE_RESET;
    for (o, deps) in outputs.iter().zip([
        format!("{} {c}", vr::X),
        format!("{} {c}", vr::V),
        format!("{} {} {} {c}", vr::X, vr::V, vr::I),
        format!("{} {c}", vr::I),
        format!("{} {} {c}", vr::X, vr::I),
        format!("{c}"),
    ]) {
        assert_eq!(attr(o, "dependencies"), Some(deps.as_str()), "{o}");
    }
    // Model Exchange: one ContinuousStateDerivative per derivative, whose `derivative` names
    // the state, its states and derivatives among the initial unknowns, and the event
    // indicator as a variable.
    let der: Vec<&str> = elements(&xml, "ContinuousStateDerivative")
        .iter()
        .filter_map(|o| attr(o, "valueReference"))
        .collect();
    let expected: Vec<String> = [vr::DER_X, vr::DER_V, vr::DER_I]
        .iter()
        .map(|v| v.to_string())
        .collect();
    assert_eq!(der, expected);
    let floats = elements(&xml, "Float64");
    for (d, s) in [(vr::DER_X, vr::X), (vr::DER_V, vr::V), (vr::DER_I, vr::I)] {
        let line = floats
            .iter()
            .find(|f| attr(f, "valueReference") == Some(d.to_string().as_str()))
            .unwrap();
        assert_eq!(attr(line, "derivative"), Some(s.to_string().as_str()));
    }
    let indicators = elements(&xml, "EventIndicator");
    let z = fmi3_slave::instance::event_indicator_vr::<Plant>(0).to_string();
    assert_eq!(indicators.len(), 1);
    assert_eq!(attr(indicators[0], "valueReference"), Some(z.as_str()));
    let zv = floats
        .iter()
        .find(|f| attr(f, "valueReference") == Some(z.as_str()))
        .unwrap();
    assert_eq!(attr(zv, "name"), Some("event_indicator_0"));
    assert_eq!(attr(zv, "causality"), Some("local"));
    let me = elements(&xml, "ModelExchange");
    assert_eq!(me.len(), 1);
    assert_eq!(attr(me[0], "canSerializeFMUState"), Some("true"));
    let initial: Vec<&str> = elements(&xml, "InitialUnknown")
        .iter()
        .filter_map(|o| attr(o, "valueReference"))
        .collect();
    assert!(
        initial.contains(&vr::I_START.to_string().as_str()),
        "the calculated parameter"
    );
    for v in [vr::X, vr::V, vr::I, vr::DER_X, vr::DER_V, vr::DER_I] {
        assert!(initial.contains(&v.to_string().as_str()), "{v}");
    }
    let cs = elements(&xml, "CoSimulation");
    for (k, v) in [
        ("hasEventMode", "true"),
        ("canGetAndSetFMUState", "true"),
        ("canSerializeFMUState", "true"),
        ("providesIntermediateUpdate", "false"),
        ("modelIdentifier", "em_actuator"),
    ] {
        assert_eq!(attr(cs[0], k), Some(v), "{k}");
    }
}

#[test]
fn the_token_is_the_documents_digest_and_the_one_the_binary_accepts() {
    let xml = model_description_of::<Plant>();
    let token = fmi3_slave::instantiation_token::<Plant>();
    assert_eq!(attr(&xml, "instantiationToken"), Some(token));
    assert_eq!(
        token,
        instantiation_token(&Plant::INFO, Plant::CLOCKS, Plant::MODEL_EXCHANGE.as_ref())
    );
    assert_ne!(token, fmi2_slave::instance::guid_of::<Plant>());
    // Another interface (no clock) is another token.
    assert_ne!(
        instantiation_token(&Plant::INFO, &[], Plant::MODEL_EXCHANGE.as_ref()),
        token
    );
    assert_ne!(
        model_description(&Plant::INFO, &[], Plant::MODEL_EXCHANGE.as_ref()),
        xml
    );
    let ok = Instance::<Plant, Sink>::new("p", token, Sink::default(), true, true);
    assert!(ok.is_ok());
    let guid = fmi2_slave::instance::guid_of::<Plant>();
    let Err((sink, why)) = Instance::<Plant, Sink>::new("p", guid, Sink::default(), true, true)
    else {
        panic!("the FMI 2.0 GUID was accepted")
    };
    assert!(why.contains("is not this FMU's"), "{why}");
    assert_eq!(sink.0.borrow().len(), 1);
}

#[test]
fn the_independent_variable_is_got_as_the_time_and_never_set() {
    let token = fmi3_slave::instantiation_token::<Plant>();
    let mut p = Instance::<Plant, Sink>::new("p", token, Sink::default(), true, true)
        .unwrap_or_else(|(_, e)| panic!("{e}"));
    p.enter_initialization_mode(None, 0.25, None).unwrap();
    let t = time_vr::<Plant>();
    let mut y = [0.0; 2];
    p.get_float64(&[t, vr::X], &mut y).unwrap();
    assert_eq!(y[0], 0.25);
    p.exit_initialization_mode().unwrap();
    p.update_discrete_states().unwrap();
    p.enter_step_mode().unwrap();
    p.do_step(0.25, 1e-5).unwrap();
    p.get_float64(&[t], &mut y[..1]).unwrap();
    assert_eq!(y[0], 0.25 + 1e-5);
    assert_eq!(p.set_float64(&[t], &[1.0]), Err(Refused::Error));
    let m = p.sink().0.borrow().last().cloned().unwrap();
    assert!(
        m.contains("is 'time', the independent variable: it cannot be set"),
        "{m}"
    );
    p.reset().unwrap();
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    assert_eq!(p.get_int32(&[t], &mut [0]), Err(Refused::Error));
    let m = p.sink().0.borrow().last().cloned().unwrap();
    assert!(
        m.contains("is 'time', the independent variable (a Float64), not Int32"),
        "{m}"
    );
    p.reset().unwrap();
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    // After `time`, the event indicator: got (the gap (b + x) / 0.1 mm), never set.
    let mut z = [0.0];
    p.get_float64(&[t + 1], &mut z).unwrap();
    assert!((z[0] - (4e-5 + 1e-5) / 1e-4).abs() < 1e-12, "{}", z[0]);
    assert_eq!(p.set_float64(&[t + 1], &[0.0]), Err(Refused::Error));
    let m = p.sink().0.borrow().last().cloned().unwrap();
    assert!(
        m.contains("is 'event_indicator_0', an event indicator"),
        "{m}"
    );
    p.reset().unwrap();
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    assert_eq!(p.get_float64(&[t + 2], &mut [0.0]), Err(Refused::Error));
    let m = p.sink().0.borrow().last().cloned().unwrap();
    assert!(
        m.contains(&format!("value references 0 to {}", t + 1)),
        "{m}"
    );
}
