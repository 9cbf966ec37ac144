//! Real outputs with a declared range: initialization that puts one outside is refused with
//! fmi2Error naming it (nothing has run yet: the parameters are ones the model cannot follow);
//! a step that puts one outside is warned about once until it is back within, and stands.

use crate::common::*;
use fmi2_slave::{
    EventLog, InputPolynomial, Instance, Model, ModelInfo, Refused, State, Status, StepError,
    Values, Variable,
};
use serde::{Deserialize, Serialize};

/// The test model with y = offset + gain·u declared within [-100, 100] m.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Bounded(TestModel);

const BOUNDED_VARS: [Variable; 10] = [
    VARS[0],
    VARS[1],
    VARS[2],
    VARS[3],
    VARS[4],
    VARS[5].with_min(-100.0).with_max(100.0),
    VARS[6],
    VARS[7],
    VARS[8],
    VARS[9],
];

impl Model for Bounded {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "bounded_model",
        variables: &BOUNDED_VARS,
        ..TestModel::INFO
    };
    fn new(values: &Values) -> Self {
        Bounded(TestModel::new(values))
    }
    fn initialize(&mut self, values: &mut Values, t: f64) -> Result<(), String> {
        self.0.initialize(values, t)
    }
    fn do_step(
        &mut self,
        values: &mut Values,
        inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        self.0.do_step(values, inputs, t, h, log)
    }
    fn check_restored(&self, values: &Values, initialized: bool) -> Result<Values, String> {
        self.0.check_restored(values, initialized)
    }
}

type B = Instance<Bounded, RecSink>;

fn instantiate() -> B {
    let guid = fmi2_slave::instance::guid_of::<Bounded>();
    match B::new("bounded", guid, RecSink::default(), true) {
        Ok(i) => i,
        Err((_, m)) => panic!("{m}"),
    }
}

fn warnings(i: &B) -> Vec<String> {
    i.sink()
        .messages
        .borrow()
        .iter()
        .filter(|m| m.0 == Status::Warning)
        .map(|m| m.2.clone())
        .collect()
}

#[test]
fn an_output_beyond_its_range_at_initialization_is_refused() {
    let mut i = instantiate();
    i.set_real(&[U], &[60.0]).unwrap(); // y = 0.5 + 2·60 = 120.5 m
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    assert_eq!(i.exit_initialization_mode(), Err(Refused::Error));
    assert_eq!(i.state(), State::Error);
    let m = i.sink().last();
    assert!(
        m.contains("fmi2ExitInitializationMode")
            && m.contains("'y' = 120.5 m is outside its declared range [-100, 100]"),
        "{m}"
    );
    // A get in Initialization Mode computes the outputs and refuses them the same way.
    let mut i = instantiate();
    i.set_real(&[U], &[-60.0]).unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    let mut y = [0.0];
    assert_eq!(i.get_real(&[Y], &mut y), Err(Refused::Error));
    assert!(
        i.sink().last().contains("'y' = -119.5 m"),
        "{}",
        i.sink().last()
    );
}

#[test]
fn an_output_beyond_its_range_after_a_step_is_warned_about_once_until_back_within() {
    let mut i = instantiate();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    let mut t = 0.0;
    let mut step = |i: &mut B, u: f64| {
        i.set_real(&[U], &[u]).unwrap();
        let r = i.do_step(t, 0.1);
        t += 0.1;
        r
    };
    step(&mut i, 1.0).unwrap();
    assert!(warnings(&i).is_empty());
    for _ in 0..3 {
        step(&mut i, 60.0).unwrap();
    }
    let w = warnings(&i);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("[bounded_model] fmi2DoStep at t = 0.1")
            && w[0].contains("'y' = 120.5 m is outside its declared range [-100, 100]"),
        "{}",
        w[0]
    );
    assert_eq!(i.state(), State::StepComplete);
    // Back within, then outside again: warned again.
    step(&mut i, 1.0).unwrap();
    step(&mut i, -60.0).unwrap();
    assert_eq!(warnings(&i).len(), 2, "{:?}", warnings(&i));
}
