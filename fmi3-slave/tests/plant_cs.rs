//! The plant (`fmu-plant`) through the FMI 3.0 Co-Simulation instance: the cycle reset through
//! the input clock `cycle_reset` against the FMI 2.0 Int32 `cycle` path, bit for bit; Event
//! Mode; logging; and every illegal call refused with fmi3Error, its reason logged (naming the
//! FMU, the call and the variable) and the instance in Terminated.

use std::cell::RefCell;

use fmi2_slave::Vr;
use fmi3_slave::{instantiation_token, Call, Instance, LogSink, Refused, State, Status};
use fmu_plant::{vr, Plant, CYCLE_RESET};

#[derive(Default)]
struct Sink(RefCell<Vec<(Status, String, String)>>);

impl LogSink for Sink {
    fn log(&self, status: Status, category: &str, message: &str) {
        self.0
            .borrow_mut()
            .push((status, category.to_string(), message.to_string()));
    }
}

impl Sink {
    fn last(&self) -> String {
        self.0
            .borrow()
            .last()
            .map(|m| m.2.clone())
            .unwrap_or_default()
    }
    fn len(&self) -> usize {
        self.0.borrow().len()
    }
}

type P3 = Instance<Plant, Sink>;

const H: f64 = 1e-5;

fn new3(logging_on: bool) -> P3 {
    Instance::new(
        "plant",
        instantiation_token::<Plant>(),
        Sink::default(),
        logging_on,
        true,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"))
}

/// Instantiated → Initialization Mode → Event Mode → Step Mode at t = 0.
fn stepping3() -> P3 {
    let mut p = new3(true);
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    p.exit_initialization_mode().unwrap();
    assert_eq!(p.state(), State::EventMode);
    p.update_discrete_states().unwrap();
    p.enter_step_mode().unwrap();
    assert_eq!(p.state(), State::StepMode);
    p
}

const OUTPUTS: [Vr; 8] = [
    vr::X,
    vr::V,
    vr::ACC,
    vr::I,
    vr::MAGNETIC_FORCE,
    vr::DER_X,
    vr::DER_V,
    vr::DER_I,
];

fn outputs3(p: &mut P3) -> ([u64; 8], i32) {
    let mut y = [0.0; 8];
    p.get_float64(&OUTPUTS, &mut y).unwrap();
    let mut r = [0];
    p.get_int32(&[vr::RESETS], &mut r).unwrap();
    (y.map(f64::to_bits), r[0])
}

/// A voltage that moves the armature: the holding voltage R·i_start plus a few volts, varying.
fn voltage(k: usize, i_start: f64) -> f64 {
    fmu_plant::physics::Params::PAPER.coil_resistance * i_start + 3.0 * (k as f64 * 0.7).sin()
}

/// The FMI 2.0 path: `cycle` raised for the steps that end at a boundary; the reset is applied
/// at the end of the step.
fn run_fmi2(steps: usize, boundaries: &[usize]) -> Vec<([u64; 8], i32)> {
    struct Sink2;
    impl fmi2_slave::LogSink for Sink2 {
        fn log(&self, _: fmi2_slave::Status, _: &str, _: &str) {}
    }
    let guid = fmi2_slave::instance::guid_of::<Plant>();
    let mut p = fmi2_slave::Instance::<Plant, Sink2>::new("plant", guid, Sink2, false)
        .unwrap_or_else(|(_, e)| panic!("{e}"));
    p.setup_experiment(None, 0.0, None).unwrap();
    p.enter_initialization_mode().unwrap();
    p.exit_initialization_mode().unwrap();
    let mut i_start = [0.0];
    p.get_real(&[vr::I_START], &mut i_start).unwrap();
    let mut cycle = 0;
    let mut out = vec![];
    for k in 0..steps {
        p.set_real(&[vr::U], &[voltage(k, i_start[0])]).unwrap();
        if boundaries.contains(&k) {
            cycle += 1;
            p.set_integer(&[vr::CYCLE], &[cycle]).unwrap();
        }
        p.do_step(p.time(), H).unwrap();
        let mut y = [0.0; 8];
        p.get_real(&OUTPUTS, &mut y).unwrap();
        let mut r = [0];
        p.get_integer(&[vr::RESETS], &mut r).unwrap();
        out.push((y.map(f64::to_bits), r[0]));
    }
    out
}

/// The FMI 3.0 clock path: after the step that ends at a boundary, Event Mode with the clock
/// `cycle_reset` set, fmi3UpdateDiscreteStates, back to Step Mode.
fn run_fmi3_clock(steps: usize, boundaries: &[usize]) -> (Vec<([u64; 8], i32)>, P3) {
    let mut p = stepping3();
    let mut i_start = [0.0];
    p.get_float64(&[vr::I_START], &mut i_start).unwrap();
    let mut out = vec![];
    for k in 0..steps {
        p.set_float64(&[vr::U], &[voltage(k, i_start[0])]).unwrap();
        let r = p.do_step(p.time(), H).unwrap();
        assert!(!r.event_handling_needed && !r.early_return && !r.terminate_simulation);
        assert_eq!(r.last_successful_time, p.time());
        if boundaries.contains(&k) {
            p.enter_event_mode().unwrap();
            p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
            let d = p.update_discrete_states().unwrap();
            assert_eq!(d, Default::default(), "nothing more to report in CS");
            p.enter_step_mode().unwrap();
        }
        out.push(outputs3(&mut p));
    }
    (out, p)
}

#[test]
fn a_cycle_reset_through_the_clock_is_the_int32_path_bit_for_bit() {
    let boundaries = [3, 7];
    let fmi2 = run_fmi2(10, &boundaries);
    let (fmi3, p) = run_fmi3_clock(10, &boundaries);
    for (k, (a, b)) in fmi2.iter().zip(&fmi3).enumerate() {
        assert_eq!(a, b, "step {k}: FMI 2.0 (cycle) and FMI 3.0 (clock) differ");
    }
    assert_eq!(fmi3[9].1, 2, "two resets");
    // The test can fail: the reset changed the state (it is the start state after a boundary,
    // and not before it).
    let x_start = fmu_plant::START.x.to_bits();
    assert_eq!(fmi3[3].0[0], x_start);
    assert_ne!(fmi3[2].0[0], x_start);
    assert_ne!(fmi3[4].0[0], fmi3[3].0[0]);
    // Without a boundary the two paths are the plain steps, which differ from the reset ones.
    let plain = run_fmi2(10, &[]);
    assert_ne!(plain[3], fmi3[3]);
    assert_eq!(plain[2], fmi3[2]);
    assert_eq!(p.state(), State::StepMode);
}

#[test]
fn the_int32_cycle_through_fmi3_is_the_fmi2_path_bit_for_bit() {
    let boundaries = [2, 5];
    let fmi2 = run_fmi2(8, &boundaries);
    let mut p = stepping3();
    let mut i_start = [0.0];
    p.get_float64(&[vr::I_START], &mut i_start).unwrap();
    let mut cycle = 0;
    for (k, expected) in fmi2.iter().enumerate() {
        p.set_float64(&[vr::U], &[voltage(k, i_start[0])]).unwrap();
        if boundaries.contains(&k) {
            cycle += 1;
            p.set_int32(&[vr::CYCLE], &[cycle]).unwrap();
        }
        p.do_step(p.time(), H).unwrap();
        assert_eq!(&outputs3(&mut p), expected, "step {k}");
    }
}

#[test]
fn event_mode_iterates_from_the_start_of_the_instant() {
    let mut p = stepping3();
    for _ in 0..5 {
        p.do_step(p.time(), H).unwrap();
    }
    let before = outputs3(&mut p);
    assert_eq!(before.1, 0);
    p.enter_event_mode().unwrap();
    // Nothing set: the outputs are the step's.
    assert_eq!(outputs3(&mut p), before);
    p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    let mut active = [false];
    p.get_clock(&[CYCLE_RESET], &mut active).unwrap();
    assert!(active[0]);
    // A get during the iteration sees the reset (the clock's partition is active) ...
    let during = outputs3(&mut p);
    assert_eq!(during.1, 1);
    assert_eq!(during.0[0], fmu_plant::START.x.to_bits());
    // ... and a new input starts the evaluation afresh: still one reset, not two.
    p.set_float64(&[vr::U], &[1.0]).unwrap();
    let with_u = outputs3(&mut p);
    assert_eq!(with_u.1, 1);
    assert_eq!(with_u.0[..3], during.0[..3], "x, v, acc do not depend on u");
    assert_ne!(with_u.0[7], during.0[7], "der(i) depends on u");
    p.update_discrete_states().unwrap();
    // The clock is deactivated by the FMU (2_3:575), and a second update resets nothing.
    p.get_clock(&[CYCLE_RESET], &mut active).unwrap();
    assert!(!active[0]);
    p.update_discrete_states().unwrap();
    assert_eq!(outputs3(&mut p), with_u);
    p.enter_step_mode().unwrap();
    assert_eq!(outputs3(&mut p), with_u);
    p.do_step(p.time(), H).unwrap();
    assert_eq!(outputs3(&mut p).1, 1);
}

#[test]
fn the_reset_is_an_event_message_when_logevents_is_on() {
    let mut p = stepping3();
    p.set_debug_logging(false, &[]).unwrap();
    p.set_debug_logging(true, &["logEvents"]).unwrap();
    p.do_step(0.0, H).unwrap();
    p.enter_event_mode().unwrap();
    p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    p.update_discrete_states().unwrap();
    let log = p.sink().0.borrow().clone();
    assert_eq!(log.len(), 1, "{log:?}");
    assert_eq!((log[0].0, log[0].1.as_str()), (Status::Ok, "logEvents"));
    assert!(log[0].2.contains("cycle_reset"), "{}", log[0].2);
}

#[test]
fn logging_respects_logging_on_and_the_categories() {
    // loggingOn = false: the logger is never called (2_3:82), the refusal still is fmi3Error.
    let mut p = new3(false);
    assert_eq!(p.do_step(0.0, H), Err(Refused::Error));
    assert_eq!(p.state(), State::Terminated);
    assert_eq!(p.sink().len(), 0);
    // Only logStatusError on: the refusal is logged.
    p.reset().unwrap();
    p.set_debug_logging(true, &["logStatusError"]).unwrap();
    assert_eq!(p.do_step(0.0, H), Err(Refused::Error));
    assert_eq!(p.sink().len(), 1);
    assert_eq!(p.sink().0.borrow()[0].1, "logStatusError");
    assert!(p.sink().last().starts_with("[em_actuator] fmi3DoStep"));
    // nCategories = 0 applies to every category (2_3:164).
    p.reset().unwrap();
    p.set_debug_logging(false, &[]).unwrap();
    assert_eq!(p.do_step(0.0, H), Err(Refused::Error));
    assert_eq!(p.sink().len(), 1);
    // logAll lets every category through.
    p.reset().unwrap();
    p.set_debug_logging(true, &["logAll"]).unwrap();
    assert_eq!(p.do_step(0.0, H), Err(Refused::Error));
    assert_eq!(p.sink().len(), 2);
    // A category not declared is refused by name.
    p.reset().unwrap();
    assert_eq!(
        p.set_debug_logging(true, &["logNothing"]),
        Err(Refused::Error)
    );
    assert!(p
        .sink()
        .last()
        .contains("unknown log category 'logNothing'"));
}

#[test]
fn instantiation_refusals_give_the_reason() {
    let token = instantiation_token::<Plant>();
    let cases: [(&str, &str, bool, &str); 3] = [
        ("  ", token, true, "instanceName"),
        ("plant", "{wrong}", true, "instantiationToken '{wrong}'"),
        ("plant", token, false, "eventModeUsed = fmi3False"),
    ];
    for (name, tok, event_mode_used, why) in cases {
        let Err((sink, e)) =
            Instance::<Plant, Sink>::new(name, tok, Sink::default(), true, event_mode_used)
        else {
            panic!("{why}: instantiated");
        };
        assert!(e.contains(why), "{e}");
        assert!(sink.last().contains(why), "{}", sink.last());
        assert!(sink
            .last()
            .starts_with("[em_actuator] fmi3InstantiateCoSimulation"));
        // loggingOn = false: nothing logged, the reason still returned.
        let Err((sink, _)) =
            Instance::<Plant, Sink>::new(name, tok, Sink::default(), false, event_mode_used)
        else {
            panic!("{why}: instantiated");
        };
        assert_eq!(sink.len(), 0);
    }
}

/// The counter without its output clock: every FMU of the project has a clock now, and this
/// is the model of an FMU without one (the same equations, `Model::CLOCKS` empty).
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct NoClocks(fmu_counter::Counter);

impl fmi2_slave::Model for NoClocks {
    const INFO: fmi2_slave::ModelInfo = <fmu_counter::Counter as fmi2_slave::Model>::INFO;
    fn new(values: &fmi2_slave::Values) -> Self {
        NoClocks(fmi2_slave::Model::new(values))
    }
    fn initialize(&mut self, values: &mut fmi2_slave::Values, t: f64) -> Result<(), String> {
        self.0.initialize(values, t)
    }
    fn do_step(
        &mut self,
        values: &mut fmi2_slave::Values,
        inputs: &[fmi2_slave::InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn fmi2_slave::EventLog,
    ) -> Result<(), fmi2_slave::StepError> {
        self.0.do_step(values, inputs, t, h, log)
    }
    fn check_restored(
        &self,
        values: &fmi2_slave::Values,
        initialized: bool,
    ) -> Result<fmi2_slave::Values, String> {
        self.0.check_restored(values, initialized)
    }
}

#[test]
fn without_event_mode_a_model_without_clocks_steps_only() {
    use fmi2_slave::Model;
    assert!(NoClocks::CLOCKS.is_empty());
    let mut c = Instance::<NoClocks, Sink>::new(
        "counter",
        instantiation_token::<NoClocks>(),
        Sink::default(),
        true,
        false,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"));
    c.enter_initialization_mode(None, 0.0, None).unwrap();
    c.exit_initialization_mode().unwrap();
    assert_eq!(c.state(), State::StepMode);
    c.do_step(0.0, 1e-3).unwrap();
    assert_eq!(c.enter_event_mode(), Err(Refused::Error));
    assert!(c.sink().last().contains("eventModeUsed = fmi3False"));
    assert!(c.sink().last().contains("4_2_co-simulation_api.adoc:154"));
    assert_eq!(c.state(), State::Terminated);
}

#[test]
fn a_discarded_step_leaves_the_instance_as_before() {
    let mut p = stepping3();
    let mut i_start = [0.0];
    p.get_float64(&[vr::I_START], &mut i_start).unwrap();
    // 50 V above the holding voltage pulls the armature onto the magnet within milliseconds.
    let u = fmu_plant::physics::Params::PAPER.coil_resistance * i_start[0] + 50.0;
    p.set_float64(&[vr::U], &[u]).unwrap();
    let mut k = 0;
    let (before, t_before) = loop {
        assert!(k < 10_000, "the gap never closed");
        let before = p.values().clone();
        let t = p.time();
        match p.do_step(t, H) {
            Ok(_) => k += 1,
            Err(r) => {
                assert_eq!(r, Refused::Discard);
                break (before, t);
            }
        }
    };
    assert!(k > 10, "the gap closed too early for a meaningful test");
    assert_eq!(p.state(), State::StepMode, "fmi3Discard: the same state");
    assert_eq!(p.time(), t_before);
    assert_eq!(p.values(), &before);
    let log = p.sink().0.borrow().last().cloned().unwrap();
    assert_eq!(
        (log.0, log.1.as_str()),
        (Status::Discard, "logStatusDiscard")
    );
    assert!(
        log.2.contains("air gap") && log.2.contains("fmi3DoStep"),
        "{}",
        log.2
    );
    // The importer may try again with other arguments: a shorter step also fails or succeeds,
    // but the instance is usable (no Terminated).
    let _ = p.do_step(t_before, H / 4.0);
    assert_ne!(p.state(), State::Terminated);
}

/// An illegal call: the state it is made in, the call, and what the reason must name.
struct Illegal {
    state: fn() -> P3,
    call: fn(&mut P3) -> Result<(), Refused>,
    reason: &'static [&'static str],
}

fn instantiated() -> P3 {
    new3(true)
}

fn initialization() -> P3 {
    let mut p = new3(true);
    p.enter_initialization_mode(None, 0.0, Some(1.0)).unwrap();
    p
}

fn event_mode() -> P3 {
    let mut p = stepping3();
    p.do_step(0.0, H).unwrap();
    p.enter_event_mode().unwrap();
    p
}

fn terminated() -> P3 {
    let mut p = stepping3();
    p.terminate().unwrap();
    p
}

fn stopping() -> P3 {
    let mut p = new3(true);
    p.enter_initialization_mode(None, 0.0, Some(2.5 * H))
        .unwrap();
    p.exit_initialization_mode().unwrap();
    p.update_discrete_states().unwrap();
    p.enter_step_mode().unwrap();
    p
}

fn ok<T>(r: Result<T, Refused>) -> Result<(), Refused> {
    r.map(|_| ())
}

const ILLEGAL: &[Illegal] = &[
    // The state machine.
    Illegal {
        state: instantiated,
        call: |p| p.get_float64(&[vr::X], &mut [0.0]),
        reason: &["fmi3GetFloat64 is not allowed in Instantiated"],
    },
    Illegal {
        state: instantiated,
        call: |p| ok(p.do_step(0.0, H)),
        reason: &["fmi3DoStep is not allowed in Instantiated"],
    },
    Illegal {
        state: instantiated,
        call: |p| p.terminate(),
        reason: &["fmi3Terminate is not allowed in Instantiated"],
    },
    Illegal {
        state: initialization,
        call: |p| p.enter_initialization_mode(None, 0.0, None),
        reason: &["fmi3EnterInitializationMode is not allowed in Initialization Mode"],
    },
    Illegal {
        state: initialization,
        call: |p| p.set_clock(&[CYCLE_RESET], &[true]),
        reason: &["fmi3SetClock is not allowed in Initialization Mode"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.set_clock(&[CYCLE_RESET], &[true]),
        reason: &["fmi3SetClock is not allowed in Step Mode"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.get_clock(&[CYCLE_RESET], &mut [false]),
        reason: &["fmi3GetClock is not allowed in Step Mode"],
    },
    Illegal {
        state: stepping3,
        call: |p| ok(p.update_discrete_states()),
        reason: &["fmi3UpdateDiscreteStates is not allowed in Step Mode"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.enter_step_mode(),
        reason: &["fmi3EnterStepMode is not allowed in Step Mode"],
    },
    Illegal {
        state: event_mode,
        call: |p| ok(p.do_step(p.time(), H)),
        reason: &["fmi3DoStep is not allowed in Event Mode"],
    },
    Illegal {
        state: event_mode,
        call: |p| p.enter_event_mode(),
        reason: &["fmi3EnterEventMode is not allowed in Event Mode"],
    },
    Illegal {
        state: event_mode,
        call: |p| p.exit_initialization_mode(),
        reason: &["fmi3ExitInitializationMode is not allowed in Event Mode"],
    },
    Illegal {
        state: terminated,
        call: |p| p.set_float64(&[vr::U], &[1.0]),
        reason: &["fmi3SetFloat64 is not allowed in Terminated"],
    },
    Illegal {
        state: terminated,
        call: |p| p.terminate(),
        reason: &["fmi3Terminate is not allowed in Terminated"],
    },
    // Functions of Model Exchange, and functions not offered.
    Illegal {
        state: stepping3,
        call: |p| Err(p.unsupported(Call::SetTime, "fmi3SetTime", "unreachable")),
        reason: &["fmi3SetTime is not a function of FMI 3.0 Co-Simulation"],
    },
    Illegal {
        state: instantiated,
        call: |p| {
            Err(p.unsupported(
                Call::EnterConfigurationMode,
                "fmi3EnterConfigurationMode",
                "this FMU has no structural parameters (2_3_common_states.adoc:690)",
            ))
        },
        reason: &["fmi3EnterConfigurationMode: this FMU has no structural parameters"],
    },
    // Which variables may be set where.
    Illegal {
        state: instantiated,
        call: |p| p.set_float64(&[vr::I_START], &[1.0]),
        reason: &[
            "fmi3SetFloat64: variable 'i_start' (calculatedParameter, fixed) cannot be set in Instantiated",
        ],
    },
    Illegal {
        state: initialization,
        call: |p| p.set_float64(&[vr::X], &[1e-5]),
        reason: &["fmi3SetFloat64: variable 'x' (output, continuous) cannot be set in Initialization Mode"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.set_float64(&[vr::X], &[1e-5]),
        reason: &["fmi3SetFloat64: variable 'x' (output, continuous) cannot be set in Step Mode"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.set_float64(&[vr::MASS], &[1.0]),
        reason: &["fmi3SetFloat64: variable 'mass' (parameter, fixed) cannot be set in Step Mode"],
    },
    Illegal {
        state: event_mode,
        call: |p| p.set_float64(&[vr::DELTA_STIFFNESS], &[1.0]),
        reason: &[
            "fmi3SetFloat64: variable 'delta_stiffness' (parameter, fixed) cannot be set in Event Mode",
        ],
    },
    Illegal {
        state: event_mode,
        call: |p| p.set_int32(&[vr::RESETS], &[1]),
        reason: &["fmi3SetInt32: variable 'resets' (output, discrete) cannot be set in Event Mode"],
    },
    // Get after set in Step Mode.
    Illegal {
        state: stepping3,
        call: |p| {
            p.set_float64(&[vr::U], &[1.0])?;
            p.get_float64(&[vr::X], &mut [0.0])
        },
        reason: &[
            "fmi3GetFloat64 after fmi3Set{VariableType} without fmi3DoStep in between",
            "4_2_co-simulation_api.adoc:66",
        ],
    },
    Illegal {
        state: stepping3,
        call: |p| {
            p.set_int32(&[vr::CYCLE], &[1])?;
            p.get_int32(&[vr::RESETS], &mut [0])
        },
        reason: &["fmi3GetInt32 after fmi3Set{VariableType} without fmi3DoStep in between"],
    },
    // Types, value references, values.
    Illegal {
        state: stepping3,
        call: |p| p.get_float64(&[vr::RESETS], &mut [0.0]),
        reason: &["fmi3GetFloat64: value reference", "'resets', a Int32 variable, not Float64"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.get_float64(&[CYCLE_RESET], &mut [0.0]),
        reason: &["fmi3GetFloat64: value reference", "'cycle_reset', a Clock, not Float64"],
    },
    Illegal {
        state: stepping3,
        // CYCLE_RESET + 1 is the independent variable `time`.
        call: |p| p.get_float64(&[CYCLE_RESET + 3], &mut [0.0]),
        reason: &[
            "fmi3GetFloat64: unknown value reference",
            "the independent variable 'time' and 1 event indicators, value references 0 to",
        ],
    },
    Illegal {
        state: stepping3,
        call: |p| p.refuse_type("fmi3GetFloat32", "Float32", &[vr::U]),
        reason: &["fmi3GetFloat32: value reference", "'u', a Float64 variable, not Float32"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.get_float64(&[vr::X, vr::V], &mut [0.0]),
        reason: &["fmi3GetFloat64: 2 value references but 1 values"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.set_float64(&[vr::U], &[f64::NAN]),
        reason: &["fmi3SetFloat64: value NaN for 'u' is not finite"],
    },
    Illegal {
        state: instantiated,
        call: |p| p.set_float64(&[vr::MAX_SUBSTEP], &[0.0]),
        reason: &["fmi3SetFloat64: value 0 for 'max_substep' is outside [1e-12, inf] [s]"],
    },
    Illegal {
        state: instantiated,
        call: |p| p.set_int32(&[vr::INTEGRATOR], &[3]),
        reason: &["fmi3SetInt32: value 3 for 'integrator' is outside [1, 2]"],
    },
    // Clocks.
    Illegal {
        state: event_mode,
        call: |p| p.set_clock(&[vr::U], &[true]),
        reason: &["fmi3SetClock: value reference", "'u', a Float64 variable, not a Clock"],
    },
    Illegal {
        state: event_mode,
        call: |p| p.set_clock(&[CYCLE_RESET], &[false]),
        reason: &["fmi3SetClock: clock 'cycle_reset' has canBeDeactivated = false"],
    },
    Illegal {
        state: event_mode,
        call: |p| p.set_clock(&[CYCLE_RESET], &[]),
        reason: &["fmi3SetClock: 1 value references but 0 values"],
    },
    Illegal {
        state: event_mode,
        call: |p| p.enter_step_mode(),
        reason: &["fmi3EnterStepMode: fmi3UpdateDiscreteStates was not called"],
    },
    Illegal {
        state: event_mode,
        call: |p| {
            p.update_discrete_states()?;
            p.set_clock(&[CYCLE_RESET], &[true])?;
            p.enter_step_mode()
        },
        reason: &["fmi3EnterStepMode: fmi3UpdateDiscreteStates was not called"],
    },
    // Steps.
    Illegal {
        state: stepping3,
        call: |p| ok(p.do_step(1.0, H)),
        reason: &["fmi3DoStep: currentCommunicationPoint 1e0 does not continue the last step"],
    },
    Illegal {
        state: stepping3,
        call: |p| ok(p.do_step(0.0, 0.0)),
        reason: &["fmi3DoStep: communicationStepSize 0e0 must be positive"],
    },
    Illegal {
        state: stopping,
        call: |p| {
            p.do_step(0.0, H)?;
            p.do_step(H, H)?;
            ok(p.do_step(2.0 * H, H))
        },
        reason: &["fmi3DoStep: step to", "goes past stopTime"],
    },
    Illegal {
        state: stepping3,
        call: |p| ok(p.do_step(0.0, 1000.0)),
        reason: &["fmi3DoStep at t = 0:", "max_substeps"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.get_output_derivatives(&[vr::X], &[1], &mut [0.0]),
        reason: &["fmi3GetOutputDerivatives: order 1 for 'x' is outside 1..=0"],
    },
    Illegal {
        state: stepping3,
        call: |p| p.get_output_derivatives(&[vr::U], &[1], &mut [0.0]),
        reason: &["fmi3GetOutputDerivatives: 'u' is not a continuous output"],
    },
    // Initialization that fails names the variable.
    Illegal {
        state: instantiated,
        call: |p| {
            p.set_float64(&[vr::X_START], &[-0.1])?;
            p.enter_initialization_mode(None, 0.0, None)?;
            p.exit_initialization_mode()
        },
        reason: &["fmi3ExitInitializationMode: initialization failed: x_start"],
    },
    Illegal {
        state: instantiated,
        call: |p| p.enter_initialization_mode(None, 0.0, Some(-1.0)),
        reason: &["fmi3EnterInitializationMode: stopTime -1e0 is not a finite time at or after startTime"],
    },
];

#[test]
fn every_illegal_call_is_refused_with_its_reason_and_terminates() {
    for (n, case) in ILLEGAL.iter().enumerate() {
        let mut p = (case.state)();
        let logged = p.sink().len();
        let r = (case.call)(&mut p);
        let log = p.sink().0.borrow().clone();
        assert_eq!(r, Err(Refused::Error), "case {n}: {:?}", case.reason);
        assert_eq!(p.state(), State::Terminated, "case {n}: {:?}", case.reason);
        assert_eq!(log.len(), logged + 1, "case {n}: one message: {log:?}");
        let (status, category, message) = &log[logged];
        assert_eq!(
            (*status, category.as_str()),
            (Status::Error, "logStatusError"),
            "case {n}"
        );
        assert!(
            message.starts_with("[em_actuator] fmi3"),
            "case {n}: {message}"
        );
        for part in case.reason {
            assert!(
                message.contains(part),
                "case {n}: '{part}' not in: {message}"
            );
        }
        // In Terminated: the getters answer, the setters and steps do not; fmi3Reset starts
        // again.
        p.get_float64(&[vr::U], &mut [0.0]).unwrap();
        assert_eq!(p.set_float64(&[vr::U], &[0.0]), Err(Refused::Error));
        p.reset().unwrap();
        assert_eq!(p.state(), State::Instantiated);
        p.enter_initialization_mode(None, 0.0, None).unwrap();
        p.exit_initialization_mode().unwrap();
        p.update_discrete_states().unwrap();
        p.enter_step_mode().unwrap();
        p.do_step(0.0, H).unwrap();
    }
}

#[test]
fn terminated_keeps_the_final_values() {
    let mut p = stepping3();
    p.do_step(0.0, H).unwrap();
    let y = outputs3(&mut p);
    p.terminate().unwrap();
    assert_eq!(p.state(), State::Terminated);
    assert_eq!(outputs3(&mut p), y);
    // Reset gives the start values back.
    p.reset().unwrap();
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    let mut x = [0.0];
    p.get_float64(&[vr::X], &mut x).unwrap();
    assert_eq!(x[0], fmu_plant::START.x);
}
