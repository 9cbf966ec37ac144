//! The variable table checks and the generated modelDescription.xml.

use crate::common::*;
use fmi2_slave::variables::check_table;
use fmi2_slave::{
    Causality, Dependencies, EventLog, Initial, InputPolynomial, Model, ModelInfo, Start,
    StepError, Values, Variability, Variable,
};
use serde::{Deserialize, Serialize};

#[test]
fn the_test_table_is_valid() {
    check_table(VARS).unwrap();
}

fn with(i: usize, f: impl FnOnce(&mut Variable)) -> Vec<Variable> {
    let mut v = VARS.to_vec();
    f(&mut v[i]);
    v
}

#[test]
fn check_table_rejects_malformed_tables() {
    let cases: Vec<(&str, Vec<Variable>, &str)> = vec![
        (
            "vr out of place",
            with(3, |v| v.vr = 4),
            "value reference 4 at position 3",
        ),
        (
            "duplicate name",
            with(4, |v| v.name = "u"),
            "'u' is used twice",
        ),
        (
            "no description",
            with(0, |v| v.description = ""),
            "no description",
        ),
        (
            "unknown unit",
            with(0, |v| v.unit = Some("furlong")),
            "unit 'furlong'",
        ),
        (
            "unit on an Integer",
            with(4, |v| v.unit = Some("m")),
            "only Real variables carry units",
        ),
        (
            "Real without unit",
            with(5, |v| v.unit = None),
            "has no unit",
        ),
        (
            "start of the wrong type",
            with(0, |v| v.start = Some(Start::Integer(1))),
            "wrong type",
        ),
        (
            "non-finite start",
            with(3, |v| v.start = Some(Start::Real(f64::NAN))),
            "not finite",
        ),
        (
            "input with initial",
            with(3, |v| v.initial = Some(Initial::Exact)),
            "must not carry 'initial'",
        ),
        (
            "input without start",
            with(3, |v| v.start = None),
            "needs a start value",
        ),
        (
            "parameter without start",
            with(0, |v| v.start = None),
            "initial=exact",
        ),
        (
            "parameter approx",
            with(0, |v| v.initial = Some(Initial::Approx)),
            "initial=exact",
        ),
        (
            "discrete parameter",
            with(0, |v| v.variability = Variability::Discrete),
            "fixed or tunable",
        ),
        (
            "calculated with start",
            with(2, |v| v.start = Some(Start::Real(1.0))),
            "must not carry a start",
        ),
        (
            "calculated output with start",
            with(6, |v| v.start = Some(Start::Real(1.0))),
            "must not carry a start",
        ),
        (
            "continuous Integer",
            with(4, |v| v.variability = Variability::Continuous),
            "cannot be continuous",
        ),
        (
            "dependencies on a non-output",
            with(2, |v| v.dependencies = Dependencies::On(&[3])),
            "only outputs",
        ),
        (
            "dependency on a non-input",
            with(5, |v| v.dependencies = Dependencies::On(&[0])),
            "neither an input nor a continuous state",
        ),
        (
            "dependency out of range",
            with(5, |v| v.dependencies = Dependencies::On(&[42])),
            "vr 42",
        ),
    ];
    for (what, table, needle) in cases {
        match check_table(&table) {
            Ok(()) => panic!("{what}: accepted"),
            Err(e) => assert!(
                e.contains(needle),
                "{what}: '{e}' does not contain '{needle}'"
            ),
        }
    }
}

/// A model whose table is broken: instantiation must refuse it.
#[derive(Clone, Serialize, Deserialize)]
struct BadModel;

const BAD_VARS: &[Variable] = &[
    Variable::parameter(0, "p", 1.0, "m", "first"),
    Variable::parameter(1, "p", 2.0, "m", "second with the same name"),
];

impl Model for BadModel {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "bad_model",
        variables: BAD_VARS,
        ..TestModel::INFO
    };
    fn new(_: &Values) -> Self {
        BadModel
    }
    fn initialize(&mut self, _: &mut Values, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn do_step(
        &mut self,
        _: &mut Values,
        _: &[InputPolynomial],
        _: f64,
        _: f64,
        _: &dyn EventLog,
    ) -> Result<(), StepError> {
        Ok(())
    }
    fn check_restored(&self, _: &Values, _: bool) -> Result<Values, String> {
        Err("never instantiated".into())
    }
}

#[test]
fn instantiation_refuses_an_invalid_table() {
    let guid = fmi2_slave::xml::guid(&BadModel::INFO);
    let r = fmi2_slave::Instance::<BadModel, RecSink>::new("bad", &guid, RecSink::default(), true);
    let Err((_, msg)) = r else {
        panic!("a table with a duplicate name was accepted")
    };
    assert!(
        msg.contains("invalid variable table") && msg.contains("'p' is used twice"),
        "{msg}"
    );
}

/// The attribute `name` of the first element in `text` (which starts at the element).
fn attr<'a>(element: &'a str, name: &str) -> Option<&'a str> {
    let end = element.find('>').unwrap_or(element.len());
    let head = &element[..end];
    let key = format!(" {name}=\"");
    let start = head.find(&key)? + key.len();
    let len = head[start..].find('"')?;
    Some(&head[start..start + len])
}

/// All elements `<tag ...>` inside the section `<section>...</section>`.
fn elements<'a>(xml: &'a str, section: &str, tag: &str) -> Vec<&'a str> {
    let open = format!("<{section}>");
    let close = format!("</{section}>");
    let Some(s) = xml.find(&open) else {
        return Vec::new();
    };
    let e = xml[s..]
        .find(&close)
        .map(|e| s + e)
        .expect("section not closed");
    let body = &xml[s..e];
    let key = format!("<{tag} ");
    body.match_indices(&key).map(|(i, _)| &body[i..]).collect()
}

#[test]
fn model_description_units() {
    let xml = fmi2_slave::xml::model_description(&TestModel::INFO);
    let declared: Vec<&str> = elements(&xml, "UnitDefinitions", "Unit")
        .iter()
        .map(|e| attr(e, "name").unwrap())
        .collect();
    let mut used: Vec<&str> = VARS.iter().filter_map(|v| v.unit).collect();
    used.sort();
    used.dedup();
    let mut d = declared.clone();
    d.sort();
    assert_eq!(
        d, used,
        "UnitDefinitions must define exactly the units used"
    );
    // Every unit attribute refers to a defined unit.
    let mut n_unit_attrs = 0;
    for (i, key) in xml.match_indices(" unit=\"") {
        let rest = &xml[i + key.len()..];
        let u = &rest[..rest.find('"').unwrap()];
        assert!(declared.contains(&u), "unit {u} used but not defined");
        n_unit_attrs += 1;
    }
    assert_eq!(
        n_unit_attrs,
        VARS.iter().filter(|v| v.unit.is_some()).count()
    );
    // Base units: V = kg m2 s-3 A-1.
    let v = elements(&xml, "UnitDefinitions", "Unit")
        .into_iter()
        .find(|e| attr(e, "name") == Some("V"))
        .unwrap();
    let base = &v[v.find("<BaseUnit").unwrap()..];
    assert_eq!(
        (
            attr(base, "kg"),
            attr(base, "m"),
            attr(base, "s"),
            attr(base, "A"),
            attr(base, "rad")
        ),
        (Some("1"), Some("2"), Some("-3"), Some("-1"), None)
    );
    let m_per_s = elements(&xml, "UnitDefinitions", "Unit")
        .into_iter()
        .find(|e| attr(e, "name") == Some("m/s"))
        .unwrap();
    let base = &m_per_s[m_per_s.find("<BaseUnit").unwrap()..];
    assert_eq!(
        (attr(base, "m"), attr(base, "s"), attr(base, "kg")),
        (Some("1"), Some("-1"), None)
    );
}

#[test]
fn model_description_variables() {
    let xml = fmi2_slave::xml::model_description(&TestModel::INFO);
    let vars = elements(&xml, "ModelVariables", "ScalarVariable");
    assert_eq!(vars.len(), VARS.len());
    for (e, v) in vars.iter().zip(VARS) {
        assert_eq!(attr(e, "name"), Some(v.name));
        assert_eq!(attr(e, "valueReference"), Some(v.vr.to_string().as_str()));
        assert_eq!(attr(e, "causality"), Some(v.causality.xml_name()));
        assert_eq!(attr(e, "variability"), Some(v.variability.xml_name()));
        assert_eq!(
            attr(e, "initial"),
            v.initial.map(|i| i.xml_name()),
            "{}",
            v.name
        );
        if v.causality == Causality::Input {
            assert!(attr(e, "initial").is_none());
        }
        let body = &e[e.find('>').unwrap() + 1..];
        let ty_el = &body[body.find('<').unwrap()..];
        let open = format!("<{}", v.ty.xml_name());
        assert!(
            ty_el.starts_with(&open) && matches!(ty_el.as_bytes()[open.len()], b' ' | b'/'),
            "{}: {ty_el}",
            v.name
        );
        assert_eq!(attr(ty_el, "unit"), v.unit);
        let start = attr(ty_el, "start");
        match v.start {
            None => assert_eq!(start, None),
            Some(Start::Real(x)) => assert_eq!(start.unwrap().parse::<f64>().unwrap(), x),
            Some(Start::Integer(x)) => assert_eq!(start, Some(x.to_string().as_str())),
            Some(Start::Boolean(x)) => assert_eq!(start, Some(x.to_string().as_str())),
            Some(Start::String(x)) => assert_eq!(start, Some(x)),
        }
    }
    assert!(xml.contains("canInterpolateInputs=\"true\""));
    assert!(xml.contains("maxOutputDerivativeOrder=\"1\""));
    assert!(xml.contains("modelIdentifier=\"test_model\""));
    assert!(xml.contains("<Category name=\"logTest\""));
    assert!(xml.contains("<Category name=\"logStatusError\""));
}

#[test]
fn model_description_structure() {
    let xml = fmi2_slave::xml::model_description(&TestModel::INFO);
    let index = |vr: u32| (vr + 1).to_string();
    // <Outputs>: every output, in order, with its dependencies (1-based indices).
    let outputs: Vec<(String, Option<String>)> = elements(&xml, "Outputs", "Unknown")
        .iter()
        .map(|e| {
            (
                attr(e, "index").unwrap().to_string(),
                attr(e, "dependencies").map(str::to_string),
            )
        })
        .collect();
    assert_eq!(
        outputs,
        vec![
            (index(Y), Some(index(U))), // y = offset + gain u: direct feed-through from u (vr 3, index 4)
            (index(X), Some(String::new())),
            (index(COUNT), Some(String::new())),
        ]
    );
    assert_eq!(index(U), "4");
    // <InitialUnknowns>: exactly the calculated outputs and the calculated parameters.
    let mut initial: Vec<String> = elements(&xml, "InitialUnknowns", "Unknown")
        .iter()
        .map(|e| attr(e, "index").unwrap().to_string())
        .collect();
    initial.sort();
    let mut expected: Vec<String> = VARS
        .iter()
        .filter(|v| {
            v.causality == Causality::CalculatedParameter
                || (v.causality == Causality::Output && v.initial == Some(Initial::Calculated))
        })
        .map(|v| index(v.vr))
        .collect();
    expected.sort();
    assert_eq!(initial, expected);
    assert_eq!(
        expected,
        vec![index(TWICE_GAIN), index(Y), index(X), index(COUNT)]
            .into_iter()
            .collect::<Vec<_>>()
    );
    // Element order required by the schema.
    let pos = |s: &str| xml.find(s).unwrap_or_else(|| panic!("{s} missing"));
    assert!(pos("<CoSimulation") < pos("<UnitDefinitions>"));
    assert!(pos("<UnitDefinitions>") < pos("<LogCategories>"));
    assert!(pos("<LogCategories>") < pos("<DefaultExperiment"));
    assert!(pos("<DefaultExperiment") < pos("<ModelVariables>"));
    assert!(pos("<ModelVariables>") < pos("<ModelStructure>"));
    assert!(pos("<Outputs>") < pos("<InitialUnknowns>"));
}

#[test]
fn guid_changes_with_the_interface() {
    const OTHER_VARS: &[Variable] = &[Variable::parameter(0, "p", 1.0, "m", "first")];
    const OTHER_VARS2: &[Variable] = &[Variable::parameter(0, "p", 1.5, "m", "first")];
    let a = ModelInfo {
        variables: OTHER_VARS,
        ..TestModel::INFO
    };
    let b = ModelInfo {
        variables: OTHER_VARS2,
        ..TestModel::INFO
    };
    assert_ne!(fmi2_slave::xml::guid(&a), fmi2_slave::xml::guid(&b));
    assert_eq!(fmi2_slave::xml::guid(&a), fmi2_slave::xml::guid(&a));
    let g = fmi2_slave::xml::guid(&TestModel::INFO);
    assert_eq!(g.len(), 38, "{g}");
    assert!(g.starts_with('{') && g.ends_with('}'));
}
