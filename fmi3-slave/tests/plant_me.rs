//! FMI 3.0 Model Exchange (`fmi3_slave::me`) on the plant and the counter: every call in
//! every state of a live Model Exchange instance against the standard's table
//! (`fmi3_slave::standard`) through the C functions; the plant's states, derivatives, event
//! indicator and cycle reset through FMI 3.0 against FMI 2.0 Model Exchange bit for bit (the
//! same `me_*` equations of the model, the same integration steps), and through the clock
//! `cycle_reset`; the counter's time events; FMU states of Model Exchange; the illegal calls,
//! each refused with fmi3Error, its reason naming the FMU, the call and the variable, and the
//! instance in Terminated.

use std::cell::RefCell;
use std::ffi::{c_int, c_void, CString};
use std::ptr::{null, null_mut};

use fmi2_slave::{Interface as I2, Vr};
use fmi3_slave::ffi::{self, Fmi3Instance};
use fmi3_slave::harness::Recorder;
use fmi3_slave::standard::{Row, ME_ALL};
use fmi3_slave::{instantiation_token, Call, Instance, LogSink, Refused, State, Status};
use fmu_counter::Counter;
use fmu_plant::{vr, Plant, CYCLE_RESET};

#[derive(Default)]
struct Sink(RefCell<Vec<(Status, String)>>);

impl LogSink for Sink {
    fn log(&self, status: Status, _category: &str, message: &str) {
        self.0.borrow_mut().push((status, message.to_string()));
    }
}

impl fmi2_slave::LogSink for Sink {
    fn log(&self, status: fmi2_slave::Status, _category: &str, message: &str) {
        let s = match status {
            fmi2_slave::Status::Ok => Status::Ok,
            fmi2_slave::Status::Warning => Status::Warning,
            fmi2_slave::Status::Discard => Status::Discard,
            fmi2_slave::Status::Error => Status::Error,
            _ => Status::Fatal,
        };
        self.0.borrow_mut().push((s, message.to_string()));
    }
}

impl Sink {
    fn last(&self) -> String {
        self.0
            .borrow()
            .last()
            .map(|m| m.1.clone())
            .unwrap_or_default()
    }
}

type P3 = Instance<Plant, Sink>;
type P2 = fmi2_slave::Instance<Plant, Sink>;

fn me3<M: fmi2_slave::Model>() -> Instance<M, Sink> {
    Instance::new_model_exchange("me", instantiation_token::<M>(), Sink::default(), true)
        .unwrap_or_else(|(_, e)| panic!("{e}"))
}

/// Instantiated → Initialization Mode → Event Mode → (update) → Continuous-Time Mode at t = 0.
fn continuous3() -> P3 {
    let mut p = me3::<Plant>();
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    p.exit_initialization_mode().unwrap();
    assert_eq!(p.state(), State::EventMode);
    let d = p.update_discrete_states().unwrap();
    assert!(!d.discrete_states_need_update);
    p.enter_continuous_time_mode().unwrap();
    assert_eq!(p.state(), State::ContinuousTimeMode);
    p
}

fn continuous2() -> P2 {
    let mut p = P2::new_for(
        I2::ModelExchange,
        "me2",
        fmi2_slave::instance::guid_of::<Plant>(),
        Sink::default(),
        true,
    )
    .map_err(|e| e.1)
    .unwrap();
    p.setup_experiment(None, 0.0, None).unwrap();
    p.enter_initialization_mode().unwrap();
    p.exit_initialization_mode().unwrap();
    p.new_discrete_states().unwrap();
    p.enter_continuous_time_mode().unwrap();
    p
}

const H: f64 = 2e-6;
const OUT: [Vr; 6] = [vr::X, vr::V, vr::ACC, vr::I, vr::MAGNETIC_FORCE, vr::DER_I];

/// What the importer's integrator needs of either interface.
trait Side {
    fn set(&mut self, t: f64, x: &[f64; 3]);
    fn der(&mut self) -> [f64; 3];
}

impl Side for P3 {
    fn set(&mut self, t: f64, x: &[f64; 3]) {
        self.set_time(t).unwrap();
        self.set_continuous_states(x).unwrap();
    }
    fn der(&mut self) -> [f64; 3] {
        let mut d = [0.0; 3];
        self.get_continuous_state_derivatives(&mut d).unwrap();
        d
    }
}

impl Side for P2 {
    fn set(&mut self, t: f64, x: &[f64; 3]) {
        self.set_time(t).unwrap();
        self.set_continuous_states(x).unwrap();
    }
    fn der(&mut self) -> [f64; 3] {
        let mut d = [0.0; 3];
        self.get_derivatives(&mut d).unwrap();
        d
    }
}

/// One explicit midpoint step from (t, x), leaving the instance at t + H.
fn midpoint(p: &mut impl Side, t: f64, x: [f64; 3]) -> [f64; 3] {
    p.set(t, &x);
    let k1 = p.der();
    let xm = [0, 1, 2].map(|j| x[j] + 0.5 * H * k1[j]);
    p.set(t + 0.5 * H, &xm);
    let k2 = p.der();
    let x1 = [0, 1, 2].map(|j| x[j] + H * k2[j]);
    p.set(t + H, &x1);
    x1
}

/// The plant through FMI 3.0 Model Exchange and through FMI 2.0 Model Exchange with the same
/// integration steps and the same voltage: states, derivatives, outputs and the gap's event
/// indicator bit for bit over 600 steps, with a cycle reset after step 200 through the Int32
/// `cycle` on both sides, and one after step 400 through the clock `cycle_reset` on FMI 3.0
/// against `cycle` on FMI 2.0.
#[test]
fn the_plant_through_fmi3_model_exchange_is_fmi2_model_exchange_bit_for_bit() {
    let mut p3 = continuous3();
    let mut p2 = continuous2();
    let mut x3 = [0.0; 3];
    let mut x2 = [0.0; 3];
    p3.get_continuous_states(&mut x3).unwrap();
    p2.get_continuous_states(&mut x2).unwrap();
    assert_eq!(x3.map(f64::to_bits), x2.map(f64::to_bits));
    let mut t = 0.0;
    let mut cycle = 0;
    let zvr = fmi3_slave::instance::event_indicator_vr::<Plant>(0);
    for k in 0..600 {
        let u = 1.0 + 2.0 * ((k as f64) * 0.01).sin();
        p3.set_float64(&[vr::U], &[u]).unwrap();
        p2.set_real(&[vr::U], &[u]).unwrap();
        x3 = midpoint(&mut p3, t, x3);
        x2 = midpoint(&mut p2, t, x2);
        t += H;
        p3.completed_integrator_step().unwrap();
        p2.completed_integrator_step().unwrap();
        let (mut y3, mut y2) = ([0.0; 6], [0.0; 6]);
        p3.get_float64(&OUT, &mut y3).unwrap();
        p2.get_real(&OUT, &mut y2).unwrap();
        assert_eq!(y3.map(f64::to_bits), y2.map(f64::to_bits), "step {k}");
        let (mut z3, mut z2, mut zv) = ([0.0], [0.0], [0.0]);
        p3.get_event_indicators(&mut z3).unwrap();
        p2.get_event_indicators(&mut z2).unwrap();
        p3.get_float64(&[zvr], &mut zv).unwrap();
        assert_eq!(z3[0].to_bits(), z2[0].to_bits());
        assert_eq!(
            zv[0].to_bits(),
            z3[0].to_bits(),
            "the variable is the indicator"
        );
        // Closed form: (b + x) / 0.1 mm with b = 4e-5 m.
        assert!((z3[0] - (4e-5 + y3[0]) / 1e-4).abs() < 1e-12);
        if k == 199 || k == 399 {
            cycle += 1;
            p3.enter_event_mode().unwrap();
            p2.enter_event_mode().unwrap();
            if k == 199 {
                p3.set_int32(&[vr::CYCLE], &[cycle]).unwrap();
            } else {
                p3.set_clock(&[CYCLE_RESET], &[true]).unwrap();
                let mut active = [false];
                p3.get_clock(&[CYCLE_RESET], &mut active).unwrap();
                assert!(active[0]);
            }
            p2.set_integer(&[vr::CYCLE], &[cycle]).unwrap();
            let d = p3.update_discrete_states().unwrap();
            let e = p2.new_discrete_states().unwrap();
            assert!(d.values_of_continuous_states_changed && e.values_of_continuous_states_changed);
            assert!(!d.discrete_states_need_update && !d.terminate_simulation);
            assert_eq!(d.next_event_time, None);
            let mut active = [true];
            p3.get_clock(&[CYCLE_RESET], &mut active).unwrap();
            assert!(
                !active[0],
                "the clock is inactive after the update (2_3:575)"
            );
            p3.enter_continuous_time_mode().unwrap();
            p2.enter_continuous_time_mode().unwrap();
            p3.get_continuous_states(&mut x3).unwrap();
            p2.get_continuous_states(&mut x2).unwrap();
            assert_eq!(x3[0], 1e-5, "x_start");
        }
        assert_eq!(x3.map(f64::to_bits), x2.map(f64::to_bits), "step {k}");
    }
    let (mut r3, mut r2) = ([0], [0]);
    p3.get_int32(&[vr::RESETS], &mut r3).unwrap();
    p2.get_integer(&[vr::RESETS], &mut r2).unwrap();
    assert_eq!((r3[0], r2[0]), (2, 2));
}

unsafe extern "C" fn record(
    env: *mut c_void,
    status: c_int,
    _c: *const std::ffi::c_char,
    m: *const std::ffi::c_char,
) {
    if let Some(rec) = (env as *const Recorder).as_ref() {
        let text = std::ffi::CStr::from_ptr(m).to_string_lossy().into_owned();
        rec.messages.lock().unwrap().push((status, text));
    }
}

const ERROR: c_int = 3;

/// A Model Exchange instance of the plant through the C functions, driven into `state`.
unsafe fn me_in(rec: &Recorder, state: State) -> Fmi3Instance {
    let token = CString::new(instantiation_token::<Plant>()).unwrap();
    let c = ffi::instantiate_model_exchange::<Plant>(
        c"me".as_ptr(),
        token.as_ptr(),
        null(),
        0,
        1,
        rec as *const Recorder as *mut c_void,
        Some(record),
    );
    assert!(!c.is_null());
    let mut f = [0u8; 5];
    let mut next = 0.0;
    let p = f.as_mut_ptr();
    let steps: &[State] = match state {
        State::Instantiated => &[],
        State::InitializationMode => &[State::InitializationMode],
        State::EventMode => &[State::InitializationMode, State::EventMode],
        State::ContinuousTimeMode => &[
            State::InitializationMode,
            State::EventMode,
            State::ContinuousTimeMode,
        ],
        State::Terminated => &[
            State::InitializationMode,
            State::EventMode,
            State::Terminated,
        ],
        State::StepMode => unreachable!(),
    };
    for s in steps {
        let st = match s {
            State::InitializationMode => {
                ffi::enter_initialization_mode::<Plant>(c, 0, 0.0, 0.0, 0, 0.0)
            }
            State::EventMode => ffi::exit_initialization_mode::<Plant>(c),
            State::ContinuousTimeMode => {
                assert_eq!(
                    ffi::update_discrete_states::<Plant>(
                        c,
                        p,
                        p.add(1),
                        p.add(2),
                        p.add(3),
                        p.add(4),
                        &mut next
                    ),
                    0
                );
                ffi::enter_continuous_time_mode::<Plant>(c)
            }
            _ => ffi::terminate::<Plant>(c),
        };
        assert_eq!(st, 0, "{s:?}");
    }
    assert_eq!((*(c as *mut ffi::Component<Plant>)).instance.state(), state);
    c
}

/// One C function per call of the table, with arguments that are legal where the call is.
unsafe fn invoke(c: Fmi3Instance, call: Call) -> c_int {
    let (mut x, mut n, mut b) = ([0.0f64; 3], 0usize, [0u8; 5]);
    let mut next = 0.0;
    let p = b.as_mut_ptr();
    let xs = [1e-5, 1e-4, 0.5];
    type Pl = Plant;
    match call {
        Call::SetDebugLogging => ffi::set_debug_logging::<Pl>(c, 1, 0, null()),
        Call::Reset => ffi::reset::<Pl>(c),
        Call::FreeInstance => 0,
        Call::FmuState => {
            let mut s = null_mut();
            let st = ffi::get_fmu_state::<Pl>(c, &mut s);
            ffi::free_fmu_state::<Pl>(c, &mut s).max(st)
        }
        Call::EnterInitializationMode => {
            ffi::enter_initialization_mode::<Pl>(c, 0, 0.0, 0.0, 0, 0.0)
        }
        Call::EnterConfigurationMode => ffi::refuse::<Pl>(
            c,
            call,
            "fmi3EnterConfigurationMode",
            "no structural parameters",
        ),
        Call::ExitConfigurationMode => ffi::refuse::<Pl>(
            c,
            call,
            "fmi3ExitConfigurationMode",
            "never in Configuration Mode",
        ),
        Call::GetNumberOfContinuousStates | Call::GetNumberOfEventIndicators => {
            ffi::get_number_of::<Pl>(c, call, &mut n)
        }
        Call::Set => ffi::set_float64::<Pl>(c, &vr::U, 1, &1.0, 1),
        Call::Get => ffi::get_float64::<Pl>(c, &vr::X, 1, x.as_mut_ptr(), 1),
        Call::ExitInitializationMode => ffi::exit_initialization_mode::<Pl>(c),
        Call::GetContinuousStates => ffi::get_continuous_states::<Pl>(c, x.as_mut_ptr(), 3),
        Call::GetContinuousStateDerivatives => {
            ffi::get_continuous_state_derivatives::<Pl>(c, x.as_mut_ptr(), 3)
        }
        Call::GetEventIndicators => ffi::get_event_indicators::<Pl>(c, x.as_mut_ptr(), 1),
        Call::GetNominalsOfContinuousStates => {
            ffi::get_nominals_of_continuous_states::<Pl>(c, x.as_mut_ptr(), 3)
        }
        Call::GetDirectionalOrAdjointDerivative => {
            ffi::refuse::<Pl>(c, call, "fmi3GetDirectionalDerivative", "not provided")
        }
        Call::GetShift | Call::GetInterval | Call::SetIntervalOrShift => {
            ffi::clock_timing::<Pl>(c, call, call.name(), null(), 0)
        }
        Call::Terminate => ffi::terminate::<Pl>(c),
        Call::SetClock => ffi::set_clock::<Pl>(c, &CYCLE_RESET, 1, &1),
        Call::GetClock => ffi::get_clock::<Pl>(c, &CYCLE_RESET, 1, p),
        Call::EvaluateDiscreteStates => {
            ffi::refuse::<Pl>(c, call, "fmi3EvaluateDiscreteStates", "not provided")
        }
        Call::UpdateDiscreteStates => ffi::update_discrete_states::<Pl>(
            c,
            p,
            p.add(1),
            p.add(2),
            p.add(3),
            p.add(4),
            &mut next,
        ),
        Call::EnterContinuousTimeMode => {
            // Legal only after the event iteration: complete it where Update is allowed.
            if (*(c as *mut ffi::Component<Pl>)).instance.state() == State::EventMode {
                ffi::update_discrete_states::<Pl>(
                    c,
                    p,
                    p.add(1),
                    p.add(2),
                    p.add(3),
                    p.add(4),
                    &mut next,
                );
            }
            ffi::enter_continuous_time_mode::<Pl>(c)
        }
        Call::EnterStepMode => ffi::enter_step_mode::<Pl>(c),
        Call::EnterEventMode => ffi::enter_event_mode::<Pl>(c),
        Call::DoStep => ffi::do_step::<Pl>(c, 0.0, 1e-5, 1, p, p.add(1), p.add(2), &mut next),
        Call::GetOutputDerivatives => {
            ffi::get_output_derivatives::<Pl>(c, &vr::X, 1, &1, x.as_mut_ptr(), 1)
        }
        Call::SetTime => ffi::set_time::<Pl>(c, 1e-6),
        Call::SetContinuousStates => ffi::set_continuous_states::<Pl>(c, xs.as_ptr(), 3),
        Call::CompletedIntegratorStep => ffi::completed_integrator_step::<Pl>(c, 1, p, p.add(1)),
        Call::GetVariableDependencies => {
            ffi::refuse::<Pl>(c, call, "fmi3GetVariableDependencies", "not provided")
        }
        Call::ActivateModelPartition => {
            ffi::refuse::<Pl>(c, call, "fmi3ActivateModelPartition", "Scheduled Execution")
        }
    }
}

/// Every call of the table in every state of a live Model Exchange instance: where the
/// standard forbids it, fmi3Error with the state machine's reason (naming the call and the
/// state or the interface) and Terminated; where it allows it, no such refusal. The functions
/// the FMU does not offer (configuration, directional derivatives, ...) are refused with their
/// own reason in every state.
#[test]
fn every_call_in_every_state_of_a_model_exchange_instance_is_the_standards() {
    let offered_nowhere = [
        Call::EnterConfigurationMode,
        Call::ExitConfigurationMode,
        Call::GetDirectionalOrAdjointDerivative,
        Call::EvaluateDiscreteStates,
        Call::GetVariableDependencies,
        Call::ActivateModelPartition,
    ];
    let mut cells = 0;
    for &state in ME_ALL {
        for &call in Call::ALL {
            let rec = Recorder::default();
            unsafe {
                let c = me_in(&rec, state);
                let before = rec.messages.lock().unwrap().len();
                let status = invoke(c, call);
                let row = Row::of(call);
                let allowed = row.me.is_some_and(|s| s.contains(&state));
                let msgs = rec.messages.lock().unwrap()[before..].to_vec();
                let machine = msgs.iter().any(|(_, m)| {
                    m.contains(&format!("is not allowed in {}", state.name()))
                        || m.contains("is not a function of FMI 3.0 Model Exchange")
                });
                let now = (*(c as *mut ffi::Component<Plant>)).instance.state();
                if !allowed {
                    assert_eq!(status, ERROR, "{call:?} in {state:?} ({})", row.cite);
                    assert!(
                        machine
                            || offered_nowhere.contains(&call)
                                && row.me.is_some_and(|s| s.is_empty()),
                        "{call:?} in {state:?}: {msgs:?}"
                    );
                    assert!(
                        msgs.iter()
                            .all(|(_, m)| m.starts_with("[em_actuator] fmi3")),
                        "{msgs:?}"
                    );
                    assert_eq!(now, State::Terminated, "{call:?} in {state:?}");
                } else {
                    assert!(
                        !machine,
                        "{call:?} in {state:?} refused by the state machine: {msgs:?}"
                    );
                    if !offered_nowhere.contains(&call) {
                        assert!(status < ERROR, "{call:?} in {state:?}: {status} {msgs:?}");
                    }
                }
                ffi::free_instance::<Plant>(c);
            }
            cells += 1;
        }
    }
    assert_eq!(cells, Call::ALL.len() * 5);
}

/// The counter, without continuous states, through FMI 3.0 Model Exchange as FMI 2.0 has it:
/// a time event at every cycle boundary (nextEventTime), reached through Continuous-Time Mode
/// and fmi3SetTime; its `cycle` counts them. nx = 0 and ni = 0 with NULL arrays.
#[test]
fn the_counters_time_events_through_model_exchange() {
    let mut c = me3::<Counter>();
    assert_eq!(c.number_of_continuous_states(), Ok(0));
    assert_eq!(c.number_of_event_indicators(), Ok(0));
    c.enter_initialization_mode(None, 0.0, None).unwrap();
    c.set_float64(&[fmu_counter::vr::CYCLE_TIME], &[5e-3])
        .unwrap();
    c.exit_initialization_mode().unwrap();
    let mut d = c.update_discrete_states().unwrap();
    for k in 1..=4 {
        let next = d.next_event_time.expect("a time event");
        assert!((next - 5e-3 * k as f64).abs() < 1e-15, "{next}");
        c.enter_continuous_time_mode().unwrap();
        c.get_continuous_state_derivatives(&mut []).unwrap();
        c.set_time(next).unwrap();
        c.completed_integrator_step().unwrap();
        c.enter_event_mode().unwrap();
        d = c.update_discrete_states().unwrap();
        let mut cycle = [0];
        c.get_int32(&[fmu_counter::vr::CYCLE], &mut cycle).unwrap();
        assert_eq!(cycle[0], k);
    }
    // SetTime back before the last event: refused, naming the times.
    c.enter_continuous_time_mode().unwrap();
    assert_eq!(c.set_time(1e-3), Err(Refused::Error));
    assert!(
        c.sink()
            .last()
            .contains("[cycle_counter] fmi3SetTime: time 0.001 is before 0.02"),
        "{}",
        c.sink().last()
    );
    unsafe {
        let rec = Recorder::default();
        let token = CString::new(instantiation_token::<Counter>()).unwrap();
        let p = ffi::instantiate_model_exchange::<Counter>(
            c"c".as_ptr(),
            token.as_ptr(),
            null(),
            0,
            1,
            &rec as *const Recorder as *mut c_void,
            Some(record),
        );
        let mut n = 7usize;
        assert_eq!(
            ffi::get_number_of::<Counter>(p, Call::GetNumberOfContinuousStates, &mut n),
            0
        );
        assert_eq!(n, 0);
        assert_eq!(
            ffi::enter_initialization_mode::<Counter>(p, 0, 0.0, 0.0, 0, 0.0),
            0
        );
        assert_eq!(ffi::get_continuous_states::<Counter>(p, null_mut(), 0), 0);
        assert_eq!(ffi::get_event_indicators::<Counter>(p, null_mut(), 0), 0);
        ffi::free_instance::<Counter>(p);
    }
}

/// FMU states of Model Exchange: saved in Continuous-Time Mode and in Event Mode with the
/// clock set, through the bytes into another instance, they continue bit for bit; a
/// Co-Simulation state is refused by a Model Exchange instance and the reverse; a tampered
/// Model Exchange field is refused with its name.
#[test]
fn model_exchange_states_round_trip_and_are_checked() {
    for in_event in [false, true] {
        let mut a = continuous3();
        let mut x = [0.0; 3];
        a.get_continuous_states(&mut x).unwrap();
        let mut t = 0.0;
        a.set_float64(&[vr::U], &[2.5]).unwrap();
        for _ in 0..20 {
            x = midpoint(&mut a, t, x);
            t += H;
            a.completed_integrator_step().unwrap();
        }
        if in_event {
            a.enter_event_mode().unwrap();
            a.set_clock(&[CYCLE_RESET], &[true]).unwrap();
        }
        let snap = a.snapshot().unwrap();
        let bytes = a
            .serialize_snapshot("fmi3SerializeFMUState", &snap)
            .unwrap();
        let mut b = me3::<Plant>();
        let back = b
            .deserialize_snapshot(&bytes)
            .unwrap_or_else(|_| panic!("{}", b.sink().last()));
        b.restore(&back).unwrap();
        assert_eq!(b.state(), a.state());
        if in_event {
            for p in [&mut a, &mut b] {
                let d = p.update_discrete_states().unwrap();
                assert!(d.values_of_continuous_states_changed);
                p.enter_continuous_time_mode().unwrap();
            }
            a.get_continuous_states(&mut x).unwrap();
            assert_eq!(x[0], 1e-5);
        }
        let mut xb = x;
        for _ in 0..20 {
            x = midpoint(&mut a, t, x);
            xb = midpoint(&mut b, t, xb);
            t += H;
            assert_eq!(x.map(f64::to_bits), xb.map(f64::to_bits));
        }
        // A Co-Simulation instance refuses it, naming the interfaces.
        let mut cs = Instance::<Plant, Sink>::new(
            "cs",
            instantiation_token::<Plant>(),
            Sink::default(),
            true,
            true,
        )
        .unwrap_or_else(|(_, e)| panic!("{e}"));
        assert_eq!(cs.restore(&back), Err(Refused::Error));
        assert!(
            cs.sink()
                .last()
                .contains("saved by a Model Exchange instance, this one is Co-Simulation"),
            "{}",
            cs.sink().last()
        );
        // Tampered: the committed time after the time, Continuous-Time Mode with the event
        // iteration not done, a field that is not the state's.
        let doc: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        let tampered: [(&str, serde_json::Value, &str); 3] = [
            (
                "/snapshot/me/committed_time",
                serde_json::json!(1000.0),
                "its committed time 1000 is not a finite time at or before its time",
            ),
            (
                "/snapshot/me/discrete_done",
                serde_json::json!(false),
                "Continuous-Time Mode without a completed event iteration",
            ),
            (
                "/snapshot/me",
                serde_json::json!({"committed_time": 0.0, "discrete_done": true, "x": 1}),
                "'/snapshot/me/x' is not a field",
            ),
        ];
        for (path, value, why) in tampered {
            if in_event && why.starts_with("Continuous") {
                continue;
            }
            let mut bad = doc.clone();
            if path == "/snapshot/me" {
                let mut me = bad.pointer(path).unwrap().clone();
                me["x"] = serde_json::json!(1);
                *bad.pointer_mut(path).unwrap() = me;
            } else {
                *bad.pointer_mut(path).unwrap() = value;
            }
            let bad = serde_json::to_vec(&bad).unwrap();
            let mut c = me3::<Plant>();
            assert_eq!(c.deserialize_snapshot(&bad).err(), Some(Refused::Error));
            assert!(c.sink().last().contains(why), "{}", c.sink().last());
            assert_eq!(c.state(), State::Terminated);
        }
    }
    // A Co-Simulation state is refused by a Model Exchange instance.
    let mut cs = Instance::<Plant, Sink>::new(
        "cs",
        instantiation_token::<Plant>(),
        Sink::default(),
        true,
        true,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"));
    let snap = cs.snapshot().unwrap();
    let mut m = me3::<Plant>();
    assert_eq!(m.restore(&snap), Err(Refused::Error));
    assert!(m
        .sink()
        .last()
        .contains("saved by a Co-Simulation instance, this one is Model Exchange"));
}

/// Illegal Model Exchange calls: fmi3Error, one reason naming the FMU, the call and the
/// variable, and Terminated.
#[test]
fn illegal_model_exchange_calls_are_refused_with_their_reason() {
    type Case = (fn(&mut P3) -> Result<(), Refused>, &'static str);
    let cases: Vec<(bool, Case)> = vec![
        (true, (|p| p.set_continuous_states(&[f64::NAN, 0.0, 0.0]), "fmi3SetContinuousStates: continuousStates[0] ('x') = NaN is not finite")),
        (true, (|p| p.set_continuous_states(&[0.0; 2]), "fmi3SetContinuousStates: nContinuousStates = 2, but this FMU has 3")),
        (true, (|p| p.get_continuous_state_derivatives(&mut [0.0; 4]), "fmi3GetContinuousStateDerivatives: nContinuousStates = 4")),
        (true, (|p| p.get_event_indicators(&mut [0.0; 2]), "fmi3GetEventIndicators: nEventIndicators = 2, but this FMU has 1")),
        (true, (|p| p.set_time(f64::INFINITY), "fmi3SetTime: time inf is not finite")),
        (true, (|p| p.set_time(-1.0), "fmi3SetTime: time -1 is before 0")),
        (true, (|p| p.set_float64(&[vr::MASS], &[1.0]), "fmi3SetFloat64: variable 'mass' (parameter, fixed) cannot be set in Continuous-Time Mode")),
        (true, (|p| p.set_int32(&[vr::CYCLE], &[1]), "fmi3SetInt32: variable 'cycle' (input, discrete) cannot be set in Continuous-Time Mode")),
        (true, (|p| p.update_discrete_states().map(|_| ()), "fmi3UpdateDiscreteStates is not allowed in Continuous-Time Mode")),
        (true, (|p| p.do_step(0.0, 1e-5).map(|_| ()), "fmi3DoStep is not a function of FMI 3.0 Model Exchange")),
        (true, (|p| p.set_clock(&[CYCLE_RESET], &[true]), "fmi3SetClock is not allowed in Continuous-Time Mode")),
        (false, (|p| p.enter_continuous_time_mode(), "fmi3EnterContinuousTimeMode before fmi3UpdateDiscreteStates returned discreteStatesNeedUpdate = fmi3False")),
        (true, (|p| p.set_float64(&[fmi3_slave::instance::event_indicator_vr::<Plant>(0)], &[1.0]), "fmi3SetFloat64: value reference 29 is 'event_indicator_0', an event indicator")),
    ];
    for (n, (in_ct, (f, why))) in cases.into_iter().enumerate() {
        let mut p = continuous3();
        if !in_ct {
            p.enter_event_mode().unwrap();
            p.set_float64(&[vr::U], &[1.0]).unwrap();
        }
        assert_eq!(f(&mut p), Err(Refused::Error), "case {n}");
        let msgs = p.sink().0.borrow().clone();
        let errors: Vec<&String> = msgs
            .iter()
            .filter(|m| m.0 == Status::Error)
            .map(|m| &m.1)
            .collect();
        assert_eq!(errors.len(), 1, "case {n}: {errors:?}");
        assert!(
            errors[0].starts_with("[em_actuator] ") && errors[0].contains(why),
            "case {n}: {}",
            errors[0]
        );
        assert_eq!(p.state(), State::Terminated, "case {n}");
        p.reset().unwrap();
        assert_eq!(p.state(), State::Instantiated);
    }
}
