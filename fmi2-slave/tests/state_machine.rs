//! The FMI 2.0 Co-Simulation state machine, the value store rules, input extrapolation, FMU
//! state snapshots and reset, driven through `Instance<TestModel, RecSink>`.

use crate::common::*;
use fmi2_slave::instance::{Call, Interface};
use fmi2_slave::{Instance, Model, Refused, State, Status, Values};

const ALL_STATES: [State; 11] = [
    State::Instantiated,
    State::InitializationMode,
    State::StepComplete,
    State::StepInProgress,
    State::StepFailed,
    State::StepCanceled,
    State::Terminated,
    State::Error,
    State::Fatal,
    State::EventMode,
    State::ContinuousTimeMode,
];

const ALL_CALLS: [Call; 27] = [
    Call::SetDebugLogging,
    Call::FreeInstance,
    Call::SetupExperiment,
    Call::EnterInitializationMode,
    Call::ExitInitializationMode,
    Call::Terminate,
    Call::Reset,
    Call::Get,
    Call::Set,
    Call::SetReal,
    Call::FmuState,
    Call::GetDirectionalDerivative,
    Call::SetRealInputDerivatives,
    Call::GetRealOutputDerivatives,
    Call::DoStep,
    Call::CancelStep,
    Call::GetStatus,
    Call::EnterEventMode,
    Call::NewDiscreteStates,
    Call::EnterContinuousTimeMode,
    Call::CompletedIntegratorStep,
    Call::SetTime,
    Call::SetContinuousStates,
    Call::GetEventIndicators,
    Call::GetContinuousStates,
    Call::GetDerivatives,
    Call::GetNominalsOfContinuousStates,
];

/// The state table of FMI 2.0.5 §4.2.4 (Co-Simulation), written out independently of the
/// implementation: the states in which each call is allowed; `None` for a function that is
/// not part of Co-Simulation.
fn cs_table(call: Call) -> Option<&'static [State]> {
    use State::*;
    Some(match call {
        Call::SetDebugLogging => &[
            Instantiated,
            InitializationMode,
            StepComplete,
            StepInProgress,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
        ],
        Call::FreeInstance | Call::Reset | Call::FmuState => &[
            Instantiated,
            InitializationMode,
            StepComplete,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
        ],
        Call::SetupExperiment | Call::EnterInitializationMode => &[Instantiated],
        Call::ExitInitializationMode => &[InitializationMode],
        Call::Terminate => &[StepComplete, StepFailed, StepCanceled],
        Call::Get | Call::GetDirectionalDerivative => &[
            InitializationMode,
            StepComplete,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
        ],
        Call::Set | Call::SetReal | Call::SetRealInputDerivatives => {
            &[Instantiated, InitializationMode, StepComplete]
        }
        Call::GetRealOutputDerivatives => {
            &[StepComplete, StepFailed, StepCanceled, Terminated, Error]
        }
        Call::DoStep => &[StepComplete],
        Call::CancelStep => &[StepInProgress],
        // The one documented leniency (see `Call::allowed`): the status getters are read-only
        // and answer in the Error state too, like every other getter.
        Call::GetStatus => &[
            StepComplete,
            StepInProgress,
            StepFailed,
            StepCanceled,
            Terminated,
            Error,
        ],
        _ => return None,
    })
}

/// The state table of FMI 2.0.5 §3.2.3 (Model Exchange; columns instantiated, Initialization
/// Mode, Event Mode, Continuous-Time Mode, terminated, error, fatal), written out independently
/// of the implementation. Cells with a number are allowed under a condition the call checks
/// (footnotes 1–5 which variables, 7 "for debugging", 8 fmi2SetTime in Event Mode only without
/// continuous states). `None` for a function that is not part of Model Exchange.
fn me_table(call: Call) -> Option<&'static [State]> {
    use State::*;
    Some(match call {
        Call::SetDebugLogging | Call::FreeInstance | Call::Reset | Call::FmuState => &[
            Instantiated,
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            Error,
        ],
        Call::SetupExperiment | Call::EnterInitializationMode => &[Instantiated],
        Call::ExitInitializationMode => &[InitializationMode],
        Call::Terminate => &[EventMode, ContinuousTimeMode],
        Call::Get | Call::GetDirectionalDerivative => &[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            Error,
        ],
        Call::SetReal => &[
            Instantiated,
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
        ],
        Call::Set => &[Instantiated, InitializationMode, EventMode],
        Call::EnterEventMode => &[EventMode, ContinuousTimeMode],
        Call::NewDiscreteStates | Call::EnterContinuousTimeMode => &[EventMode],
        Call::CompletedIntegratorStep | Call::SetContinuousStates => &[ContinuousTimeMode],
        Call::SetTime => &[EventMode, ContinuousTimeMode],
        Call::GetEventIndicators | Call::GetContinuousStates | Call::GetDerivatives => &[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            Error,
        ],
        Call::GetNominalsOfContinuousStates => &[
            Instantiated,
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
            Error,
        ],
        Call::SetRealInputDerivatives
        | Call::GetRealOutputDerivatives
        | Call::DoStep
        | Call::CancelStep
        | Call::GetStatus => return None,
    })
}

fn spec_allows(call: Call, s: State) -> bool {
    cs_table(call).is_some_and(|t| t.contains(&s))
}

#[test]
fn state_table_matches_fmi2_cs_table() {
    for call in ALL_CALLS {
        for s in ALL_STATES {
            assert_eq!(
                call.allowed_for(Interface::CoSimulation, s),
                spec_allows(call, s),
                "{} in {s:?}",
                call.name()
            );
        }
    }
}

#[test]
fn state_table_matches_fmi2_me_table() {
    for call in ALL_CALLS {
        assert_eq!(
            call.belongs_to(Interface::ModelExchange),
            me_table(call).is_some(),
            "{}",
            call.name()
        );
        for s in ALL_STATES {
            assert_eq!(
                call.allowed_for(Interface::ModelExchange, s),
                me_table(call).is_some_and(|t| t.contains(&s)),
                "{} in {s:?}",
                call.name()
            );
        }
    }
}

/// An instance brought into state `s` through the API. StepInProgress, StepCanceled and Fatal
/// cannot be reached by a synchronous FMU; they are entered by restoring a snapshot that
/// carries them.
fn in_state(s: State) -> Inst {
    let mut i = new_instance();
    match s {
        State::Instantiated => {}
        State::InitializationMode => {
            i.setup_experiment(None, 0.0, None).unwrap();
            i.enter_initialization_mode().unwrap();
        }
        State::StepComplete => i = stepping(0.0),
        State::StepFailed => {
            i = stepping(0.0);
            i.set_real(&[U], &[DISCARD_U]).unwrap();
            assert_eq!(i.do_step(0.0, 1e-3), Err(Refused::Discard));
        }
        State::Terminated => {
            i = stepping(0.0);
            i.terminate().unwrap();
        }
        State::Error => {
            i = stepping(0.0);
            i.set_real(&[U], &[ERROR_U]).unwrap();
            assert_eq!(i.do_step(0.0, 1e-3), Err(Refused::Error));
        }
        State::StepInProgress | State::StepCanceled | State::Fatal => {
            i = stepping(0.0);
            let mut snap = i.snapshot().unwrap();
            snap.state = s;
            i.restore(&snap).unwrap();
        }
        State::EventMode | State::ContinuousTimeMode => unreachable!("Model Exchange states"),
    }
    assert_eq!(i.state(), s);
    i.sink().clear();
    i
}

type Op = fn(&mut Inst) -> Result<(), Refused>;

fn stepping_snapshot_bytes() -> (fmi2_slave::Snapshot<TestModel>, Vec<u8>) {
    let mut i = stepping(0.0);
    let s = i.snapshot().unwrap();
    let b = i.serialize_snapshot(&s).unwrap();
    (s, b)
}

/// Every function of the API with legal arguments, grouped by the call whose state rule
/// governs it. `unsupported` marks calls that answer fmi2Error even where they are allowed.
fn operations() -> Vec<(Call, &'static str, Op, bool)> {
    vec![
        (
            Call::SetDebugLogging,
            "set_debug_logging",
            |i| i.set_debug_logging(true, &[]),
            false,
        ),
        (
            Call::FreeInstance,
            "free_instance",
            |i| i.check(Call::FreeInstance),
            false,
        ),
        (
            Call::SetupExperiment,
            "setup_experiment",
            |i| i.setup_experiment(Some(1e-6), 0.0, Some(10.0)),
            false,
        ),
        (
            Call::EnterInitializationMode,
            "enter_initialization_mode",
            |i| i.enter_initialization_mode(),
            false,
        ),
        (
            Call::ExitInitializationMode,
            "exit_initialization_mode",
            |i| i.exit_initialization_mode(),
            false,
        ),
        (Call::Terminate, "terminate", |i| i.terminate(), false),
        (Call::Reset, "reset", |i| i.reset(), false),
        (
            Call::Get,
            "get_real",
            |i| {
                let mut o = [0.0];
                i.get_real(&[Y], &mut o)
            },
            false,
        ),
        (
            Call::Get,
            "get_integer",
            |i| {
                let mut o = [0];
                i.get_integer(&[COUNT], &mut o)
            },
            false,
        ),
        (
            Call::Get,
            "get_boolean",
            |i| {
                let mut o = [true];
                i.get_boolean(&[FLAG], &mut o)
            },
            false,
        ),
        (
            Call::Get,
            "get_string",
            |i| i.get_string(&[LABEL]).map(|_| ()),
            false,
        ),
        (Call::Set, "set_real", |i| i.set_real(&[U], &[2.0]), false),
        (
            Call::Set,
            "set_integer",
            |i| i.set_integer(&[N], &[4]),
            false,
        ),
        (
            Call::Set,
            "set_boolean",
            |i| i.set_boolean(&[FLAG], &[true]),
            false,
        ),
        (
            Call::Set,
            "set_string",
            |i| i.set_string(&[LABEL], &["bye".to_string()]),
            false,
        ),
        (
            Call::FmuState,
            "snapshot",
            |i| i.snapshot().map(|_| ()),
            false,
        ),
        (
            Call::FmuState,
            "restore",
            |i| i.restore(&stepping_snapshot_bytes().0),
            false,
        ),
        (
            Call::FmuState,
            "serialize_snapshot",
            |i| {
                i.serialize_snapshot(&stepping_snapshot_bytes().0)
                    .map(|_| ())
            },
            false,
        ),
        (
            Call::FmuState,
            "deserialize_snapshot",
            |i| {
                i.deserialize_snapshot(&stepping_snapshot_bytes().1)
                    .map(|_| ())
            },
            false,
        ),
        (
            Call::GetDirectionalDerivative,
            "get_directional_derivative",
            |i| Err(i.unsupported(Call::GetDirectionalDerivative, "not provided")),
            true,
        ),
        (
            Call::SetRealInputDerivatives,
            "set_real_input_derivatives",
            |i| i.set_real_input_derivatives(&[U], &[1], &[0.5]),
            false,
        ),
        (
            Call::GetRealOutputDerivatives,
            "get_real_output_derivatives",
            |i| {
                let mut o = [0.0];
                i.get_real_output_derivatives(&[X], &[1], &mut o)
            },
            false,
        ),
        (
            Call::DoStep,
            "do_step",
            |i| {
                let t = i.time();
                i.do_step(t, 1e-3)
            },
            false,
        ),
        (
            Call::CancelStep,
            "cancel_step",
            |i| Err(i.unsupported(Call::CancelStep, "synchronous")),
            true,
        ),
        (
            Call::GetStatus,
            "get_status",
            |i| i.check(Call::GetStatus),
            false,
        ),
    ]
}

#[test]
fn every_call_in_every_state() {
    for (call, what, op, unsupported) in operations() {
        for s in &ALL_STATES[..9] {
            let s = *s;
            let mut i = in_state(s);
            let r = op(&mut i);
            // The message names the exact function (fmi2GetReal, not the family fmi2GetXXX).
            let illegal_msg = format!(" is not allowed in state {s:?}");
            let _family = call.name();
            if spec_allows(call, s) {
                if unsupported {
                    assert_eq!(r, Err(Refused::Error), "{what} in {s:?}");
                    assert!(
                        !i.sink().last().contains("is not allowed in state"),
                        "{what} in {s:?}: {}",
                        i.sink().last()
                    );
                } else {
                    assert_eq!(
                        r,
                        Ok(()),
                        "{what} in {s:?} should be allowed: {:?}",
                        i.sink().messages.borrow()
                    );
                }
            } else {
                assert_eq!(r, Err(Refused::Error), "{what} in {s:?} should be refused");
                // FMI 2.0 §2.1.3: after fmi2Error the instance is in the Error state (Fatal stays).
                let expected = if s == State::Fatal {
                    State::Fatal
                } else {
                    State::Error
                };
                assert_eq!(i.state(), expected, "a refused {what} in {s:?}");
                let msgs = i.sink().messages.borrow();
                assert_eq!(msgs.len(), 1, "{what} in {s:?}: {msgs:?}");
                assert_eq!(msgs[0].0, Status::Error);
                assert_eq!(msgs[0].1, "logStatusError");
                assert!(
                    msgs[0].2.contains(&illegal_msg) && msgs[0].2.contains("] fmi2"),
                    "{what} in {s:?}: message '{}'",
                    msgs[0].2
                );
            }
        }
    }
}

#[test]
fn transitions_follow_the_state_machine() {
    let mut i = new_instance();
    assert_eq!(i.state(), State::Instantiated);
    i.setup_experiment(None, 0.0, None).unwrap();
    assert_eq!(i.state(), State::Instantiated);
    i.enter_initialization_mode().unwrap();
    assert_eq!(i.state(), State::InitializationMode);
    i.exit_initialization_mode().unwrap();
    assert_eq!(i.state(), State::StepComplete);
    i.do_step(0.0, 0.1).unwrap();
    assert_eq!(i.state(), State::StepComplete);
    i.terminate().unwrap();
    assert_eq!(i.state(), State::Terminated);
    // Terminated: results can still be read.
    assert_eq!(get_i(&mut i, COUNT), 1 + 3);
    i.reset().unwrap();
    assert_eq!(i.state(), State::Instantiated);
}

#[test]
fn unknown_value_references_and_wrong_types() {
    let mut i = stepping(0.0);
    let mut r = [0.0; 2];
    let m = refused(&mut i, |i| i.get_real(&[Y, 99], &mut r));
    assert!(m.contains("unknown value reference 99"), "{}", m);
    assert!(m.contains("fmi2GetReal"));

    let m = refused(&mut i, |i| i.get_real(&[COUNT], &mut r[..1]));
    assert!(
        m.contains("'count'") && m.contains("Integer") && m.contains("not Real"),
        "{m}"
    );

    let mut n = [0];
    let m = refused(&mut i, |i| i.get_integer(&[U], &mut n));
    assert!(m.contains("'u'"), "{}", m);
    let mut b = [false];
    let m = refused(&mut i, |i| i.get_boolean(&[LABEL], &mut b));
    assert!(m.contains("'label'"));
    let m = refused(&mut i, |i| i.get_string(&[FLAG]).map(|_| ()));
    assert!(m.contains("'flag'"));
    let m = refused(&mut i, |i| i.get_string(&[1000]).map(|_| ()));
    assert!(m.contains("unknown value reference 1000"));

    let m = refused(&mut i, |i| i.set_real(&[1000], &[1.0]));
    assert!(m.contains("fmi2SetReal") && m.contains("1000"));
    let m = refused(&mut i, |i| i.set_real(&[N], &[1.0]));
    assert!(m.contains("'n'"));
    let m = refused(&mut i, |i| i.set_integer(&[U], &[1]));
    assert!(m.contains("fmi2SetInteger") && m.contains("'u'"));
    let m = refused(&mut i, |i| i.set_boolean(&[N], &[true]));
    assert!(m.contains("'n'"), "{m}");
    let m = refused(&mut i, |i| i.set_string(&[FLAG], &["x".into()]));
    assert!(m.contains("'flag'"), "{m}");
    let m = refused(&mut i, |i| i.set_real_input_derivatives(&[N], &[1], &[1.0]));
    assert!(m.contains("'n'"), "{m}");
    let m = refused(&mut i, |i| {
        i.set_real_input_derivatives(&[77], &[1], &[1.0])
    });
    assert!(m.contains("unknown value reference 77"));

    // None of the refused sets counts as a set: a get is still allowed and nothing changed.
    assert_eq!(get_i(&mut i, N), 3);
    assert_eq!(get_r(&mut i, U), 1.0);
}

#[test]
fn causality_rules() {
    // Step Mode: only inputs and tunable parameters.
    let mut i = stepping(0.0);
    for (vr, name) in [
        (GAIN, "gain"),
        (Y, "y"),
        (X, "x"),
        (TWICE_GAIN, "twice_gain"),
    ] {
        let before = i.values().r(vr);
        let m = refused(&mut i, |i| i.set_real(&[vr], &[1.0]));
        assert!(
            m.contains(&format!("'{name}'")) && m.contains("cannot be set in state StepComplete"),
            "{m}"
        );
        assert_eq!(
            i.values().r(vr).to_bits(),
            before.to_bits(),
            "{name} changed"
        );
    }
    let m = refused(&mut i, |i| i.set_integer(&[COUNT], &[1]));
    assert!(m.contains("'count'"));
    i.set_real(&[OFFSET], &[1.5]).unwrap();
    i.set_boolean(&[FLAG], &[true]).unwrap();
    i.set_string(&[LABEL], &["tuned".into()]).unwrap();
    i.set_integer(&[N], &[10]).unwrap();
    i.do_step(0.0, 0.1).unwrap();
    // The tunable offset acts in the next step: y = offset + gain u.
    assert_eq!(get_r(&mut i, Y), 1.5 + 2.0 * 1.0);
    assert_eq!(get_i(&mut i, COUNT), 1 + 10);
    assert_eq!(i.get_string(&[LABEL]).unwrap(), vec!["tuned".to_string()]);

    // Before initialization: outputs and calculated parameters are not settable, fixed
    // parameters and inputs are.
    let mut i = new_instance();
    let m = refused(&mut i, |i| i.set_real(&[Y], &[1.0]));
    assert!(m.contains("'y'") && m.contains("Instantiated"));
    let m = refused(&mut i, |i| i.set_real(&[TWICE_GAIN], &[1.0]));
    assert!(m.contains("'twice_gain'"));
    i.set_real(&[GAIN], &[3.0]).unwrap();
    i.set_real(&[U], &[2.0]).unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    let m = refused(&mut i, |i| i.set_real(&[X], &[1.0]));
    assert!(m.contains("InitializationMode"));
    i.set_real(&[GAIN], &[4.0]).unwrap();
    // In Initialization Mode set and get interleave, and calculated values follow.
    assert_eq!(get_r(&mut i, TWICE_GAIN), 8.0);
    assert_eq!(get_r(&mut i, Y), 0.5 + 4.0 * 2.0);
    i.set_real(&[U], &[3.0]).unwrap();
    assert_eq!(get_r(&mut i, Y), 0.5 + 4.0 * 3.0);
    i.exit_initialization_mode().unwrap();
    assert_eq!(get_r(&mut i, TWICE_GAIN), 8.0);
}

#[test]
fn min_and_max_are_enforced() {
    let mut i = new_instance();
    let m = refused(&mut i, |i| i.set_real(&[GAIN], &[-1.0]));
    assert!(m.contains("'gain'") && m.contains("outside"), "{}", m);
    assert_eq!(i.values().r(GAIN), 2.0);
    i.set_real(&[GAIN], &[0.0]).unwrap();
    let m = refused(&mut i, |i| i.set_real(&[OFFSET], &[10.5]));
    assert!(m.contains("'offset'"));
    i.set_real(&[OFFSET], &[10.0]).unwrap();
}

#[test]
fn non_finite_values_are_refused_and_not_stored() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        // In every state where sets are allowed.
        for s in [
            State::Instantiated,
            State::InitializationMode,
            State::StepComplete,
        ] {
            let mut i = in_state(s);
            i.set_real(&[U], &[4.0]).unwrap();
            i.sink().clear();
            // A rejected call changes nothing, also for the values before the bad one.
            let m = refused(&mut i, |i| i.set_real(&[U, OFFSET], &[5.0, bad]));
            assert!(m.contains("'offset'") && m.contains("not finite"), "{m}");
            assert_eq!(i.values().r(U), 4.0);
            assert_eq!(i.values().r(OFFSET), 0.5);
            let m = refused(&mut i, |i| i.set_real(&[U], &[bad]));
            assert!(m.contains("'u'"), "{m}");
            assert_eq!(i.values().r(U), 4.0);
            let snap = i.snapshot().unwrap();
            assert_eq!(snap.inputs[U as usize].value, 4.0);

            // Input derivatives.
            i.set_real_input_derivatives(&[U], &[1], &[0.25]).unwrap();
            i.sink().clear();
            let m = refused(&mut i, |i| {
                i.set_real_input_derivatives(&[U, U], &[2, 1], &[1.0, bad])
            });
            assert!(
                m.contains("'u'") && m.contains("not finite") && m.contains("order 1"),
                "{m}"
            );
            let p = i.snapshot().unwrap().inputs[U as usize];
            assert_eq!(
                (p.value, p.d1, p.d2),
                (4.0, 0.25, 0.0),
                "the rejected call changed the polynomial"
            );
        }
    }
}

#[test]
fn input_derivative_arguments_are_checked() {
    let mut i = stepping(0.0);
    for order in [0, 3, -1] {
        let m = refused(&mut i, |i| {
            i.set_real_input_derivatives(&[U], &[order], &[1.0])
        });
        assert!(m.contains(&format!("order {order}")), "{}", m);
    }
    let m = refused(&mut i, |i| {
        i.set_real_input_derivatives(&[OFFSET], &[1], &[1.0])
    });
    assert!(m.contains("'offset' is not a continuous Real input"), "{m}");
    let m = refused(&mut i, |i| i.set_real_input_derivatives(&[Y], &[1], &[1.0]));
    assert!(m.contains("'y' is not a continuous Real input"), "{m}");
    let p = i.snapshot().unwrap().inputs[U as usize];
    assert_eq!((p.d1, p.d2), (0.0, 0.0));
}

#[test]
fn do_step_arguments_are_checked() {
    let mut i = new_instance();
    i.setup_experiment(None, 1.0, Some(1.5)).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    for h in [0.0, -1e-3, f64::NAN, f64::INFINITY, -0.0] {
        let m = refused(&mut i, |i| i.do_step(1.0, h));
        assert!(m.contains("communicationStepSize"), "{}", m);
    }
    // The first step must start at startTime.
    for tc in [0.0, 1.1, 0.999, f64::NAN] {
        let m = refused(&mut i, |i| i.do_step(tc, 0.1));
        assert!(m.contains("does not continue the last step"), "{}", m);
    }
    i.do_step(1.0, 0.25).unwrap();
    assert_eq!(i.time(), 1.25);
    // Each next step starts where the last ended.
    let m = refused(&mut i, |i| i.do_step(1.0, 0.1));
    assert!(m.contains("1.25"), "{m}");
    let m = refused(&mut i, |i| i.do_step(1.3, 0.1));
    assert!(m.contains("1.25"), "{m}");
    // Past stopTime.
    let m = refused(&mut i, |i| i.do_step(1.25, 0.26));
    assert!(m.contains("stopTime"), "{}", m);
    // A refused step changes nothing but the state (checked by `refused`).
    assert_eq!(i.time(), 1.25);
    assert_eq!(get_i(&mut i, COUNT), 1 + 3);
    assert_eq!(i.state(), State::StepComplete);
    // Exactly to stopTime is fine.
    i.do_step(1.25, 0.25).unwrap();
    assert_eq!(i.time(), 1.5);
}

#[test]
fn setup_experiment_arguments_are_checked() {
    let mut i = new_instance();
    let m = refused(&mut i, |i| i.setup_experiment(None, f64::NAN, None));
    assert!(m.contains("startTime NaN is not finite"), "{m}");
    let m = refused(&mut i, |i| i.setup_experiment(None, 1.0, Some(0.5)));
    assert!(m.contains("stopTime"));
    let m = refused(&mut i, |i| i.setup_experiment(Some(-1.0), 0.0, None));
    assert!(m.contains("tolerance"));
    i.setup_experiment(Some(1e-8), 0.0, Some(0.0)).unwrap();
}

/// A get after a set at a communication point is the master's error (FMI 2.0 §4.2.1), but
/// harmless: it is answered from the inputs as set, with one warning per instance, and the next
/// step is what it would have been without it.
#[test]
fn get_after_set_is_answered_from_the_inputs_as_set_and_warned_once() {
    let mut i = stepping(0.0);
    let mut twin = stepping(0.0);
    assert_eq!(get_r(&mut i, Y), 0.5 + 2.0);
    let x_before = get_r(&mut i, X);
    i.set_real(&[U], &[2.0]).unwrap();
    twin.set_real(&[U], &[2.0]).unwrap();
    i.sink().clear();
    // y feeds u through; x is a state, unchanged until the step.
    assert_eq!(get_r(&mut i, Y), 0.5 + 2.0 * 2.0);
    assert_eq!(get_r(&mut i, X), x_before);
    let mut d = [0.0];
    i.get_real_output_derivatives(&[X], &[1], &mut d).unwrap();
    let mut n = [0];
    i.get_integer(&[COUNT], &mut n).unwrap();
    assert_eq!(i.state(), State::StepComplete);
    let msgs = i.sink().messages.borrow().clone();
    assert_eq!(msgs.len(), 1, "{msgs:?}");
    assert_eq!(
        (msgs[0].0, msgs[0].1.as_str()),
        (Status::Warning, "logStatusWarning")
    );
    assert!(
        msgs[0].2.contains("fmi2GetReal after fmi2SetXXX"),
        "{}",
        msgs[0].2
    );
    // The step that follows is the twin's, which was never read in between.
    i.do_step(0.0, 0.1).unwrap();
    twin.do_step(0.0, 0.1).unwrap();
    assert_eq!(i.values(), twin.values());
    // Once per instance.
    let warnings = |i: &Inst| {
        i.sink()
            .messages
            .borrow()
            .iter()
            .filter(|m| m.0 == Status::Warning)
            .count()
    };
    i.set_integer(&[N], &[1]).unwrap();
    assert_eq!(get_i(&mut i, COUNT), 1 + 1);
    assert_eq!(warnings(&i), 1);
    // Sets in Initialization Mode are no communication point: no warning there.
    let mut j = new_instance();
    j.setup_experiment(None, 0.0, None).unwrap();
    j.enter_initialization_mode().unwrap();
    j.set_real(&[U], &[3.0]).unwrap();
    assert_eq!(get_r(&mut j, Y), 0.5 + 2.0 * 3.0);
    assert_eq!(j.sink().count(), 0);
}

/// u(t) = u + u'(t − t0) + u''(t − t0)²/2, the value set at t0; the test model's y is
/// offset + gain·u at the communication point and x the integral of gain·u.
#[test]
fn input_polynomial() {
    let (gain, offset) = (2.0, 0.5);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-13 * b.abs().max(1.0);
    let mut i = stepping(0.0);
    i.set_real(&[U], &[2.0]).unwrap();
    i.set_real_input_derivatives(&[U, U], &[1, 2], &[3.0, 4.0])
        .unwrap();
    let u = |t: f64| 2.0 + 3.0 * t + 4.0 * t * t / 2.0;
    let int_u = |t: f64| 2.0 * t + 1.5 * t * t + 4.0 / 6.0 * t * t * t;
    i.do_step(0.0, 0.1).unwrap();
    assert!(close(get_r(&mut i, Y), offset + gain * u(0.1)));
    assert!(close(get_r(&mut i, X), gain * int_u(0.1)));
    let mut d = [0.0; 2];
    i.get_real_output_derivatives(&[X, Y], &[1, 1], &mut d)
        .unwrap();
    assert!(close(d[0], gain * u(0.1)));
    assert!(close(d[1], gain * (3.0 + 4.0 * 0.1)));
    // Without new sets the same polynomial goes on being used.
    i.do_step(0.1, 0.15).unwrap();
    assert!(
        close(get_r(&mut i, Y), offset + gain * u(0.25)),
        "{} vs {}",
        get_r(&mut i, Y),
        offset + gain * u(0.25)
    );
    assert!(close(get_r(&mut i, X), gain * int_u(0.25)));
    let x_at = get_r(&mut i, X);

    // A new value without derivatives: derivatives zero.
    i.set_real(&[U], &[5.0]).unwrap();
    i.do_step(0.25, 0.1).unwrap();
    assert_eq!(get_r(&mut i, Y), offset + gain * 5.0);
    assert!(close(get_r(&mut i, X), x_at + gain * 5.0 * 0.1));
    i.get_real_output_derivatives(&[Y], &[1], &mut d[..1])
        .unwrap();
    assert_eq!(d[0], 0.0);

    // Derivatives set before the value at the same point are wiped by the value.
    i.set_real_input_derivatives(&[U], &[1], &[100.0]).unwrap();
    i.set_real(&[U], &[6.0]).unwrap();
    i.do_step(0.35, 0.1).unwrap();
    assert_eq!(get_r(&mut i, Y), offset + gain * 6.0);

    // A derivative alone continues from the current value at the current time.
    i.set_real_input_derivatives(&[U], &[1], &[10.0]).unwrap();
    i.do_step(0.45, 0.1).unwrap();
    assert!(close(get_r(&mut i, Y), offset + gain * (6.0 + 10.0 * 0.1)));

    // Derivatives given in Instantiated / Initialization Mode apply from startTime.
    let mut i = new_instance();
    i.set_real(&[U], &[1.0]).unwrap();
    i.set_real_input_derivatives(&[U], &[1], &[2.0]).unwrap();
    i.setup_experiment(None, 3.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.set_real_input_derivatives(&[U], &[2], &[8.0]).unwrap();
    i.exit_initialization_mode().unwrap();
    i.do_step(3.0, 0.5).unwrap();
    assert!(close(
        get_r(&mut i, Y),
        offset + gain * (1.0 + 2.0 * 0.5 + 8.0 * 0.25 / 2.0)
    ));
}

#[test]
fn output_derivative_orders() {
    let mut i = stepping(0.0);
    let mut o = [0.0];
    assert_eq!(
        i.get_real_output_derivatives(&[X], &[2], &mut o),
        Err(Refused::Error)
    );
    assert!(i.sink().last().contains("maxOutputDerivativeOrder"));
    assert_eq!(
        i.get_real_output_derivatives(&[X], &[0], &mut o),
        Err(Refused::Error)
    );
    assert_eq!(
        i.get_real_output_derivatives(&[U], &[1], &mut o),
        Err(Refused::Error)
    );
    assert!(i.sink().last().contains("'u' is not an output"));
    assert_eq!(
        i.get_real_output_derivatives(&[COUNT], &[1], &mut o),
        Err(Refused::Error)
    );
    i.get_real_output_derivatives(&[X], &[1], &mut o).unwrap();
    assert_eq!(o[0], 2.0 * 1.0);
}

/// Drive one step with varying inputs (derivatives, integer input, step sizes).
fn drive(i: &mut Inst, k: usize) {
    let t = i.time();
    let kf = k as f64;
    i.set_real(&[U], &[(0.37 * kf).sin()]).unwrap();
    i.set_real_input_derivatives(&[U, U], &[1, 2], &[(0.11 * kf).cos(), 0.3 * kf])
        .unwrap();
    i.set_integer(&[N], &[k as i32 % 4]).unwrap();
    if k == 7 {
        i.set_real(&[OFFSET], &[0.125]).unwrap();
    }
    i.do_step(t, 1e-3 * (1.0 + 0.1 * kf)).unwrap();
}

fn record(i: &mut Inst) -> (u64, u64, u64, i32, u64) {
    let mut d = [0.0];
    i.get_real_output_derivatives(&[X], &[1], &mut d).unwrap();
    (
        get_r(i, Y).to_bits(),
        get_r(i, X).to_bits(),
        d[0].to_bits(),
        get_i(i, COUNT),
        i.time().to_bits(),
    )
}

#[test]
fn snapshot_restore_continues_bit_identically() {
    let mut a = stepping(0.25);
    for k in 0..5 {
        drive(&mut a, k);
    }
    let snap = a.snapshot().unwrap();
    let bytes = a.serialize_snapshot(&snap).unwrap();
    let first: Vec<_> = (5..15)
        .map(|k| {
            drive(&mut a, k);
            record(&mut a)
        })
        .collect();
    let end_model = a.model().clone();

    // Back in time in the same instance.
    a.restore(&snap).unwrap();
    assert_eq!(a.time(), snap.time);
    let again: Vec<_> = (5..15)
        .map(|k| {
            drive(&mut a, k);
            record(&mut a)
        })
        .collect();
    assert_eq!(first, again);
    assert_eq!(a.model(), &end_model);

    // Into a second, freshly instantiated instance through the serialized form.
    let mut b = new_instance();
    let s2 = b
        .deserialize_snapshot(&bytes)
        .unwrap_or_else(|_| panic!("{}", b.sink().last()));
    assert_eq!(s2.values, snap.values);
    b.restore(&s2).unwrap();
    assert_eq!(b.state(), State::StepComplete);
    let third: Vec<_> = (5..15)
        .map(|k| {
            drive(&mut b, k);
            record(&mut b)
        })
        .collect();
    assert_eq!(first, third);
    assert_eq!(b.model(), &end_model);

    // The snapshot does not change when the instance moves on.
    assert_eq!(a.serialize_snapshot(&snap).unwrap(), bytes);
}

#[test]
fn snapshot_after_set_keeps_the_set_values() {
    let mut a = stepping(0.0);
    a.set_real(&[U], &[3.0]).unwrap();
    a.set_real_input_derivatives(&[U], &[1], &[1.5]).unwrap();
    let snap = a.snapshot().unwrap();
    a.do_step(0.0, 0.1).unwrap();
    let y = get_r(&mut a, Y);
    let mut b = new_instance();
    b.restore(&snap).unwrap();
    b.do_step(0.0, 0.1).unwrap();
    assert_eq!(get_r(&mut b, Y).to_bits(), y.to_bits());
}

#[test]
fn serialized_state_with_a_wrong_envelope_is_refused() {
    let mut a = stepping(0.0);
    let snap = a.snapshot().unwrap();
    let bytes = a.serialize_snapshot(&snap).unwrap();
    let good: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    let cases: [(&str, serde_json::Value, &str); 4] = [
        (
            "version",
            serde_json::json!(fmi2_slave::instance::STATE_VERSION + 1),
            "version",
        ),
        ("format", serde_json::json!("some other format"), "format"),
        (
            "model_identifier",
            serde_json::json!("other_model"),
            "other_model",
        ),
        (
            "guid",
            serde_json::json!("{00000000-0000-0000-0000-000000000000}"),
            "{00000000-0000-0000-0000-000000000000}",
        ),
    ];
    for (field, value, needle) in cases {
        let mut v = good.clone();
        assert!(v.get(field).is_some(), "the envelope has no field {field}");
        v[field] = value;
        let bad = serde_json::to_vec(&v).unwrap();
        let mut b = new_instance();
        assert_eq!(
            b.deserialize_snapshot(&bad).err(),
            Some(Refused::Error),
            "{field}"
        );
        let m = b.sink().last();
        assert!(
            m.contains("fmi2DeSerializeFMUstate") && m.contains(needle),
            "{field}: {m}"
        );
    }
    let mut b = new_instance();
    assert_eq!(
        b.deserialize_snapshot(&bytes[..bytes.len() / 2]).err(),
        Some(Refused::Error)
    );
    assert_eq!(b.deserialize_snapshot(b"").err(), Some(Refused::Error));
    // The untouched bytes are accepted.
    b.deserialize_snapshot(&serde_json::to_vec(&good).unwrap())
        .unwrap();

    // A snapshot whose value store does not fit this model.
    let mut wrong = snap.clone();
    wrong.values.real.pop();
    let mut c = stepping(0.0);
    assert_eq!(c.restore(&wrong), Err(Refused::Error));
    assert!(c.sink().last().contains("does not belong"));
}

#[test]
fn reset_returns_to_start_values_and_reinitializes() {
    let fresh_outputs = {
        let mut f = stepping(0.5);
        f.do_step(0.5, 0.1).unwrap();
        record(&mut f)
    };
    for from in [
        State::StepComplete,
        State::StepFailed,
        State::Terminated,
        State::Error,
        State::InitializationMode,
    ] {
        let mut i = in_state(from);
        if from == State::StepComplete {
            i.set_real(&[OFFSET], &[7.0]).unwrap();
            i.set_boolean(&[FLAG], &[true]).unwrap();
            i.set_string(&[LABEL], &["changed".into()]).unwrap();
            i.set_real_input_derivatives(&[U], &[1], &[9.0]).unwrap();
            i.do_step(0.0, 0.1).unwrap();
        }
        i.reset().unwrap();
        assert_eq!(i.state(), State::Instantiated);
        assert_eq!(i.time(), 0.0);
        assert!(!i.terminated());
        let start = Values::from_start(TestModel::INFO.variables);
        assert_eq!(i.values(), &start, "after reset from {from:?}");
        assert_eq!(i.model(), &TestModel::new(&start));
        assert!(i
            .snapshot()
            .unwrap()
            .inputs
            .iter()
            .all(|p| p.d1 == 0.0 && p.d2 == 0.0));
        i.setup_experiment(None, 0.5, None).unwrap();
        i.enter_initialization_mode().unwrap();
        i.exit_initialization_mode().unwrap();
        i.do_step(0.5, 0.1).unwrap();
        assert_eq!(record(&mut i), fresh_outputs, "after reset from {from:?}");
        assert_eq!(i.get_string(&[LABEL]).unwrap(), vec!["hello".to_string()]);
    }
}

#[test]
fn model_errors_and_discards() {
    // Discard: StepFailed, terminated, state of the step start kept, message logged.
    let mut i = stepping(0.0);
    i.do_step(0.0, 0.1).unwrap();
    let before = i.snapshot().unwrap();
    i.set_real(&[U], &[DISCARD_U]).unwrap();
    i.sink().clear();
    assert_eq!(i.do_step(0.1, 0.1), Err(Refused::Discard));
    assert_eq!(i.state(), State::StepFailed);
    assert!(i.terminated());
    assert_eq!(i.time(), 0.1);
    assert_eq!(i.model(), &before.model);
    let msgs = i.sink().messages.borrow().clone();
    assert_eq!(msgs.len(), 1);
    assert_eq!(
        (msgs[0].0, msgs[0].1.as_str()),
        (Status::Discard, "logStatusDiscard")
    );
    assert!(
        msgs[0].2.contains("magic value 555") && msgs[0].2.contains("t = 0.1"),
        "{}",
        msgs[0].2
    );
    // A retry needs the state from before the step.
    assert_eq!(i.do_step(0.1, 0.1), Err(Refused::Error));
    i.restore(&before).unwrap();
    assert_eq!(i.state(), State::StepComplete);
    assert!(!i.terminated());
    i.do_step(0.1, 0.1).unwrap();

    // Error from the model: state Error, only reset/free/get/state calls remain.
    let mut i = stepping(0.0);
    i.set_real(&[U], &[ERROR_U]).unwrap();
    assert_eq!(i.do_step(0.0, 0.1), Err(Refused::Error));
    assert_eq!(i.state(), State::Error);
    assert!(i.sink().last().contains("magic value 777"));
    assert_eq!(get_r(&mut i, U), ERROR_U);
    i.reset().unwrap();

    // An initialization error names the variable and leaves the instance in Error.
    let mut i = new_instance();
    i.set_real(&[GAIN], &[6.0]).unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    let mut o = [0.0];
    assert_eq!(i.get_real(&[TWICE_GAIN], &mut o), Err(Refused::Error));
    assert!(i.sink().last().contains("gain = 6"), "{}", i.sink().last());
    assert_eq!(i.exit_initialization_mode(), Err(Refused::Error));
    assert_eq!(i.state(), State::Error);
}

#[test]
fn debug_logging_and_events() {
    let mut i = Inst::new("quiet", &guid(), RecSink::default(), false)
        .map_err(|e| e.1)
        .unwrap();
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    i.exit_initialization_mode().unwrap();
    i.do_step(0.0, 0.1).unwrap();
    assert_eq!(i.sink().count(), 0, "events logged with logging off");
    // Errors are delivered even with logging off.
    refused(&mut i, |i| i.do_step(5.0, 0.1));
    assert_eq!(i.sink().count(), 1);
    i.sink().clear();

    let m = refused(&mut i, |i| i.set_debug_logging(true, &["logNothing"]));
    assert!(m.contains("unknown log category 'logNothing'"), "{m}");
    assert!(m.contains("logTest"), "declared categories are listed");
    i.sink().clear();
    i.set_debug_logging(true, &["logStatusError"]).unwrap();
    i.do_step(0.1, 0.1).unwrap();
    assert_eq!(i.sink().count(), 0, "logEvents not enabled");
    i.set_debug_logging(true, &["logEvents"]).unwrap();
    i.do_step(0.2, 0.1).unwrap();
    let msgs = i.sink().messages.borrow().clone();
    assert_eq!(msgs.len(), 1);
    assert_eq!(
        (msgs[0].0, msgs[0].1.as_str(), msgs[0].2.as_str()),
        (Status::Ok, "logEvents", "step 3 done")
    );
    i.sink().clear();
    i.set_debug_logging(true, &["logAll"]).unwrap();
    i.do_step(0.3, 0.1).unwrap();
    assert_eq!(i.sink().count(), 1);
    i.set_debug_logging(false, &[]).unwrap();
    i.do_step(0.4, 0.1).unwrap();
    assert_eq!(i.sink().count(), 1);
    i.set_debug_logging(true, &[]).unwrap();
    i.do_step(0.5, 0.1).unwrap();
    assert_eq!(i.sink().count(), 2);
}

#[test]
fn instantiation_checks_guid() {
    let r = Inst::new("x", "{not-the-guid}", RecSink::default(), true);
    let Err((_, msg)) = r else {
        panic!("wrong GUID accepted")
    };
    assert!(
        msg.contains("{not-the-guid}") && msg.contains(&guid()),
        "{msg}"
    );
    // The GUID is the one written into the model description.
    let xml = fmi2_slave::xml::model_description(&TestModel::INFO);
    assert!(xml.contains(&format!("guid=\"{}\"", guid())));
    let _: Instance<TestModel, RecSink> = new_instance();
}

// --- Model Exchange: every call in every state of the ME state machine --------------------

use crate::common::me::{me_continuous, me_instance, MeInst};

const ME_STATES: [State; 7] = [
    State::Instantiated,
    State::InitializationMode,
    State::EventMode,
    State::ContinuousTimeMode,
    State::Terminated,
    State::Error,
    State::Fatal,
];

/// A Model Exchange instance brought into state `s` through the API (Fatal by a restored
/// snapshot that carries it).
fn me_in_state(s: State) -> MeInst {
    let mut i = me_instance();
    match s {
        State::Instantiated => {}
        State::InitializationMode => {
            i.setup_experiment(None, 0.0, None).unwrap();
            i.enter_initialization_mode().unwrap();
        }
        State::EventMode => {
            i = me_continuous();
            i.enter_event_mode().unwrap();
        }
        State::ContinuousTimeMode => i = me_continuous(),
        State::Terminated => {
            i = me_continuous();
            i.terminate().unwrap();
        }
        State::Error => {
            i = me_continuous();
            assert_eq!(
                i.set_integer(&[crate::common::me::N], &[1]),
                Err(Refused::Error)
            );
        }
        State::Fatal => {
            i = me_continuous();
            let mut snap = i.snapshot().unwrap();
            snap.state = State::Fatal;
            i.restore(&snap).unwrap();
        }
        _ => unreachable!(),
    }
    assert_eq!(i.state(), s);
    i.sink().clear();
    i
}

type MeOp = fn(&mut MeInst) -> Result<(), Refused>;

/// Every function of the API with arguments legal in every state the table allows it in
/// (fmi2SetTime in Event Mode is the conditional cell of footnote 8, tested apart).
fn me_operations() -> Vec<(Call, &'static str, MeOp)> {
    use crate::common::me::{K, N, U, X};
    vec![
        (Call::SetDebugLogging, "set_debug_logging", |i| {
            i.set_debug_logging(true, &[])
        }),
        (Call::FreeInstance, "free_instance", |i| {
            i.check(Call::FreeInstance)
        }),
        (Call::SetupExperiment, "setup_experiment", |i| {
            i.setup_experiment(None, 0.0, None)
        }),
        (
            Call::EnterInitializationMode,
            "enter_initialization_mode",
            |i| i.enter_initialization_mode(),
        ),
        (
            Call::ExitInitializationMode,
            "exit_initialization_mode",
            |i| i.exit_initialization_mode(),
        ),
        (Call::Terminate, "terminate", |i| i.terminate()),
        (Call::Reset, "reset", |i| i.reset()),
        (Call::Get, "get_real", |i| i.get_real(&[X], &mut [0.0])),
        (Call::Set, "set_integer", |i| i.set_integer(&[N], &[0])),
        (Call::SetReal, "set_real", |i| i.set_real(&[U], &[2.0])),
        (Call::FmuState, "get_fmu_state", |i| {
            i.snapshot().map(|_| ())
        }),
        (Call::GetDirectionalDerivative, "directional", |i| {
            match i.unsupported(Call::GetDirectionalDerivative, "not provided") {
                // Allowed where the table allows it, but not provided: the reason is not the state.
                Refused::Error if !i.sink().last().contains("is not allowed") => Ok(()),
                r => Err(r),
            }
        }),
        (
            Call::SetRealInputDerivatives,
            "set_real_input_derivatives",
            |i| i.set_real_input_derivatives(&[U], &[1], &[1.0]),
        ),
        (
            Call::GetRealOutputDerivatives,
            "get_real_output_derivatives",
            |i| i.get_real_output_derivatives(&[X], &[1], &mut [0.0]),
        ),
        (Call::DoStep, "do_step", |i| i.do_step(0.0, 0.1)),
        (Call::GetStatus, "get_status", |i| {
            i.status("fmi2GetStatus", fmi2_slave::StatusKind::DoStepStatus)
                .map(|_| ())
        }),
        (Call::EnterEventMode, "enter_event_mode", |i| {
            i.enter_event_mode()
        }),
        (Call::NewDiscreteStates, "new_discrete_states", |i| {
            i.new_discrete_states().map(|_| ())
        }),
        (
            Call::EnterContinuousTimeMode,
            "enter_continuous_time_mode",
            |i| {
                // After the event iteration (the condition of the cell).
                if i.state() == State::EventMode {
                    i.new_discrete_states()?;
                }
                i.enter_continuous_time_mode()
            },
        ),
        (
            Call::CompletedIntegratorStep,
            "completed_integrator_step",
            |i| i.completed_integrator_step().map(|_| ()),
        ),
        (Call::SetContinuousStates, "set_continuous_states", |i| {
            i.set_continuous_states(&[0.75])
        }),
        (Call::GetEventIndicators, "get_event_indicators", |i| {
            i.get_event_indicators(&mut [0.0])
        }),
        (Call::GetContinuousStates, "get_continuous_states", |i| {
            i.get_continuous_states(&mut [0.0])
        }),
        (Call::GetDerivatives, "get_derivatives", |i| {
            i.get_derivatives(&mut [0.0])
        }),
        (Call::GetNominalsOfContinuousStates, "get_nominals", |i| {
            i.get_nominals_of_continuous_states(&mut [0.0])
        }),
        (Call::SetReal, "set_real_parameter", |i| {
            // k is fixed: settable before initialization only (footnotes 1 and 3).
            match i.state() {
                State::Instantiated | State::InitializationMode => i.set_real(&[K], &[3.0]),
                _ => i.set_real(&[U], &[3.0]),
            }
        }),
    ]
}

#[test]
fn every_me_call_in_every_me_state() {
    for (call, what, op) in me_operations() {
        for s in ME_STATES {
            let mut i = me_in_state(s);
            let r = op(&mut i);
            let allowed = me_table(call).is_some_and(|t| t.contains(&s));
            if allowed {
                assert_eq!(
                    r,
                    Ok(()),
                    "{what} in {s:?}: {:?}",
                    i.sink().messages.borrow()
                );
            } else {
                assert_eq!(r, Err(Refused::Error), "{what} in {s:?} should be refused");
                let m = i.sink().last();
                assert!(
                    m.contains("is not allowed in state")
                        || m.contains("is not a function of FMI 2.0 Model Exchange"),
                    "{what} in {s:?}: {m}"
                );
                let expected = if s == State::Fatal {
                    State::Fatal
                } else {
                    State::Error
                };
                assert_eq!(i.state(), expected, "{what} in {s:?}");
            }
        }
    }
}

#[test]
fn cs_instance_refuses_the_me_functions() {
    let mut i = stepping(0.0);
    assert_eq!(i.get_derivatives_cs_probe(), Err(Refused::Error));
    assert!(
        i.sink()
            .last()
            .contains("not a function of FMI 2.0 Co-Simulation"),
        "{}",
        i.sink().last()
    );
    assert_eq!(i.state(), State::Error);
}

trait Probe {
    fn get_derivatives_cs_probe(&mut self) -> Result<(), Refused>;
}

impl Probe for Inst {
    fn get_derivatives_cs_probe(&mut self) -> Result<(), Refused> {
        self.check(Call::GetDerivatives)
    }
}
