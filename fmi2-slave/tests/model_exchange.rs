//! The Model Exchange side of the layer, driven through `Instance<MeModel, RecSink>`: the
//! equations reach the importer's integrator, events, every refusal named, FMU states in ME.

use crate::common::me::*;
use crate::common::RecSink;
use fmi2_slave::{Instance, Interface, Refused, State};

fn refused(i: &mut MeInst, f: impl FnOnce(&mut MeInst) -> Result<(), Refused>) -> String {
    assert_eq!(f(i), Err(Refused::Error));
    assert_eq!(i.state(), State::Error);
    i.sink().last()
}

/// Explicit Euler through fmi2SetTime / fmi2GetDerivatives / fmi2SetContinuousStates converges
/// to the closed form x(t) = u/k + (x0 − u/k) e^{−kt} (first order: the error halves with h).
#[test]
fn the_importer_integrates_the_equations() {
    let euler = |n: usize| {
        let mut i = me_continuous();
        let h = 1.0 / n as f64;
        let mut x = [0.0];
        i.get_continuous_states(&mut x).unwrap();
        for k in 0..n {
            let mut dx = [0.0];
            i.get_derivatives(&mut dx).unwrap();
            x[0] += h * dx[0];
            i.set_time((k + 1) as f64 * h).unwrap();
            i.set_continuous_states(&x).unwrap();
            assert_eq!(i.completed_integrator_step().unwrap(), (false, false));
        }
        let mut y = [0.0];
        i.get_real(&[X], &mut y).unwrap();
        assert_eq!(y[0], x[0], "the output is the state");
        x[0]
    };
    let exact = 0.5 + 0.5 * (-2.0f64).exp();
    let (e1, e2) = (euler(1000) - exact, euler(2000) - exact);
    assert!((e1 / e2 - 2.0).abs() < 0.01, "{e1} {e2}");
    assert!(e1.abs() < 1e-3, "{e1}");
}

#[test]
fn events_time_events_and_a_discrete_input() {
    let mut i = me_instance();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    assert_eq!(i.state(), State::EventMode);
    let info = i.new_discrete_states().unwrap();
    assert_eq!(info.next_event_time, Some(1.0));
    assert!(!info.values_of_continuous_states_changed);
    i.enter_continuous_time_mode().unwrap();
    i.set_time(0.5).unwrap();
    i.set_continuous_states(&[0.25]).unwrap();
    let mut z = [0.0];
    i.get_event_indicators(&mut z).unwrap();
    assert_eq!(z[0], -0.25);
    i.enter_event_mode().unwrap();
    // A discrete input is set in Event Mode, and resets the state at the event.
    i.set_integer(&[N], &[1]).unwrap();
    let info = i.new_discrete_states().unwrap();
    assert!(info.values_of_continuous_states_changed);
    let mut x = [0.0];
    i.get_continuous_states(&mut x).unwrap();
    assert_eq!(x[0], 1.0);
    let mut y = [0.0];
    i.get_real(&[X], &mut y).unwrap();
    assert_eq!(y[0], 1.0);
    i.enter_continuous_time_mode().unwrap();
    // In Continuous-Time Mode a state may be set by its variable (§3.2.3, footnote 5).
    i.set_real(&[X], &[0.75]).unwrap();
    i.get_continuous_states(&mut x).unwrap();
    assert_eq!(x[0], 0.75);
    i.terminate().unwrap();
    assert_eq!(i.state(), State::Terminated);
}

#[test]
fn illegal_calls_are_refused_with_their_reason() {
    let m = refused(&mut me_continuous(), |i| i.set_integer(&[N], &[1]));
    assert!(
        m.contains("fmi2SetInteger is not allowed in state ContinuousTimeMode"),
        "{m}"
    );
    let m = refused(&mut me_continuous(), |i| i.set_real(&[K], &[1.0]));
    assert!(m.contains("'k'"), "{m}");
    let m = refused(&mut me_continuous(), |i| i.get_derivatives(&mut [0.0, 0.0]));
    assert!(
        m.contains("fmi2GetDerivatives") && m.contains("nx = 2") && m.contains("has 1"),
        "{m}"
    );
    let m = refused(&mut me_continuous(), |i| i.get_event_indicators(&mut []));
    assert!(m.contains("ni = 0"), "{m}");
    let m = refused(&mut me_continuous(), |i| {
        i.set_continuous_states(&[f64::NAN])
    });
    assert!(m.contains("'x'") && m.contains("not finite"), "{m}");
    let mut i = me_continuous();
    i.set_time(0.5).unwrap();
    i.completed_integrator_step().unwrap();
    let m = refused(&mut i, |i| i.set_time(0.25));
    assert!(m.contains("fmi2SetTime") && m.contains("before 0.5"), "{m}");
    let m = refused(&mut me_continuous(), |i| i.set_time(f64::INFINITY));
    assert!(m.contains("not finite"), "{m}");
    let mut i = me_continuous();
    i.enter_event_mode().unwrap();
    let m = refused(&mut i, |i| i.enter_continuous_time_mode());
    assert!(m.contains("before fmi2NewDiscreteStates"), "{m}");
    // A value set at an event takes effect through the event iteration.
    let mut i = me_continuous();
    i.enter_event_mode().unwrap();
    i.new_discrete_states().unwrap();
    i.set_integer(&[N], &[1]).unwrap();
    let m = refused(&mut i, |i| i.enter_continuous_time_mode());
    assert!(m.contains("before fmi2NewDiscreteStates"), "{m}");
    let mut i = me_continuous();
    i.enter_event_mode().unwrap();
    i.new_discrete_states().unwrap();
    let m = refused(&mut i, |i| i.set_time(2.0));
    assert!(m.contains("footnote 8"), "{m}");
    let m = refused(&mut me_continuous(), |i| i.do_step(0.0, 0.1));
    assert!(
        m.contains("fmi2DoStep is not a function of FMI 2.0 Model Exchange"),
        "{m}"
    );
}

#[test]
fn a_state_outside_the_domain_is_discarded_not_passed_on() {
    let mut i = me_continuous();
    i.set_continuous_states(&[555.0]).unwrap();
    let mut dx = [7.0];
    assert_eq!(i.get_derivatives(&mut dx), Err(Refused::Discard));
    assert!(
        i.sink().last().contains("x = 555 is outside the domain"),
        "{}",
        i.sink().last()
    );
    assert_eq!(
        i.state(),
        State::ContinuousTimeMode,
        "fmi2Discard: the instance stays usable"
    );
    i.set_continuous_states(&[0.5]).unwrap();
    i.get_derivatives(&mut dx).unwrap();
    assert_eq!(dx[0], 1.0 - 2.0 * 0.5);
}

#[test]
fn fmu_states_in_model_exchange() {
    let mut a = me_continuous();
    a.set_time(0.25).unwrap();
    a.set_continuous_states(&[0.8]).unwrap();
    let snap = a.snapshot().unwrap();
    let bytes = a.serialize_snapshot(&snap).unwrap();
    a.set_time(0.5).unwrap();
    a.set_continuous_states(&[0.1]).unwrap();
    a.restore(&snap).unwrap();
    let mut x = [0.0];
    a.get_continuous_states(&mut x).unwrap();
    assert_eq!((a.time(), x[0]), (0.25, 0.8));
    // Into another instance through the serialized form: the same state, the same derivatives.
    let mut b = me_instance();
    let s = b.deserialize_snapshot(&bytes).unwrap();
    b.restore(&s).unwrap();
    assert_eq!(b.state(), State::ContinuousTimeMode);
    let (mut da, mut db) = ([0.0], [0.0]);
    a.get_derivatives(&mut da).unwrap();
    b.get_derivatives(&mut db).unwrap();
    assert_eq!(da, db);
    // A Co-Simulation instance of the same model refuses a Model Exchange state.
    let mut c: MeInst = Instance::new_for(
        Interface::CoSimulation,
        "cs",
        fmi2_slave::instance::guid_of::<MeModel>(),
        RecSink::default(),
        true,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"));
    assert_eq!(c.restore(&s), Err(Refused::Error));
    assert!(
        c.sink()
            .last()
            .contains("saved by a Model Exchange instance"),
        "{}",
        c.sink().last()
    );
}

#[test]
fn a_co_simulation_only_model_refuses_model_exchange() {
    let r = crate::common::Inst::new_for(
        Interface::ModelExchange,
        "x",
        &crate::common::guid(),
        RecSink::default(),
        true,
    );
    match r {
        Err((_, e)) => assert!(e.contains("supports only fmi2CoSimulation"), "{e}"),
        Ok(_) => panic!("instantiated"),
    }
}

#[test]
fn an_output_beyond_its_range_is_warned_about_once() {
    let mut i = me_continuous();
    i.set_continuous_states(&[20.0]).unwrap();
    let mut y = [0.0];
    i.get_real(&[X], &mut y).unwrap();
    assert_eq!(y[0], 20.0);
    let warned = |i: &MeInst| {
        i.sink()
            .messages
            .borrow()
            .iter()
            .filter(|m| {
                m.0 == fmi2_slave::Status::Warning && m.2.contains("outside its declared range")
            })
            .count()
    };
    assert_eq!(warned(&i), 1, "{:?}", i.sink().messages.borrow());
    i.set_continuous_states(&[21.0]).unwrap();
    i.get_real(&[X], &mut y).unwrap();
    assert_eq!(warned(&i), 1, "said once until back within");
    i.set_continuous_states(&[1.0]).unwrap();
    i.get_real(&[X], &mut y).unwrap();
    i.set_continuous_states(&[30.0]).unwrap();
    i.get_real(&[X], &mut y).unwrap();
    assert_eq!(warned(&i), 2);
}
