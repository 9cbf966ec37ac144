//! The FMI 3.0 C functions (`fmi3_slave::ffi`, exported by `export_fmi3!`) for the plant:
//! a run through them against the safe instance bit for bit, the logger callback with its
//! environment, NULL and foreign pointers, and panics caught at the boundary.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

use fmi2_slave::{
    Capabilities, DefaultExperiment, EventLog, InputPolynomial, Model, ModelInfo, StepError,
    Values, Variable,
};
use fmi3_slave::ffi::{self, Fmi3Instance};
use fmi3_slave::instantiation_token;
use fmu_plant::{vr, Plant, CYCLE_RESET};
use serde::{Deserialize, Serialize};

fmi3_slave::export_fmi3!(fmu_plant::Plant);
use fmi3_exports::*;

const OK: c_int = 0;
const DISCARD: c_int = 2;
const ERROR: c_int = 3;
const H: f64 = 1e-5;

/// (environment, status, category, message) of every message, from all tests (each test
/// filters by its own environment pointer).
static LOG: Mutex<Vec<(usize, c_int, String, String)>> = Mutex::new(Vec::new());

unsafe extern "C" fn logger(
    env: *mut c_void,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    let s = |p: *const c_char| CStr::from_ptr(p).to_string_lossy().into_owned();
    LOG.lock().unwrap_or_else(|p| p.into_inner()).push((
        env as usize,
        status,
        s(category),
        s(message),
    ));
}

/// The messages logged with environment `env`.
fn messages(env: usize) -> Vec<(c_int, String, String)> {
    LOG.lock()
        .unwrap_or_else(|p| p.into_inner())
        .iter()
        .filter(|m| m.0 == env)
        .map(|m| (m.1, m.2.clone(), m.3.clone()))
        .collect()
}

/// A distinct environment pointer per test.
fn env(tag: &'static u8) -> *mut c_void {
    tag as *const u8 as *mut c_void
}

fn instantiate(env: *mut c_void, event_mode_used: bool, logging_on: bool) -> Fmi3Instance {
    let name = CString::new("plant").unwrap();
    let token = CString::new(instantiation_token::<Plant>()).unwrap();
    unsafe {
        fmi3InstantiateCoSimulation(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            logging_on as u8,
            event_mode_used as u8,
            0,
            null(),
            0,
            env,
            Some(logger),
            None,
        )
    }
}

unsafe fn update(c: Fmi3Instance) -> c_int {
    let (mut a, mut b, mut d, mut e, mut f) = (9u8, 9u8, 9u8, 9u8, 9u8);
    let mut t = -1.0;
    let s = fmi3UpdateDiscreteStates(c, &mut a, &mut b, &mut d, &mut e, &mut f, &mut t);
    if s == OK {
        assert_eq!([a, b, d, e, f], [0; 5], "nothing to report");
    }
    s
}

unsafe fn step(c: Fmi3Instance, t: f64) -> c_int {
    let (mut ev, mut term, mut early) = (9u8, 9u8, 9u8);
    let mut last = -1.0;
    let s = fmi3DoStep(c, t, H, 0, &mut ev, &mut term, &mut early, &mut last);
    if s == OK {
        assert_eq!([ev, term, early], [0; 3]);
        assert_eq!(last, t + H);
    }
    s
}

const OUTPUTS: [u32; 5] = [vr::X, vr::V, vr::ACC, vr::I, vr::DER_I];

#[test]
fn a_run_through_the_c_functions_is_the_safe_instance_bit_for_bit() {
    static TAG: u8 = 1;
    let env = env(&TAG);
    // The safe instance.
    struct Quiet;
    impl fmi3_slave::LogSink for Quiet {
        fn log(&self, _: fmi3_slave::Status, _: &str, _: &str) {}
    }
    let mut p = fmi3_slave::Instance::<Plant, Quiet>::new(
        "plant",
        instantiation_token::<Plant>(),
        Quiet,
        false,
        true,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"));
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    p.exit_initialization_mode().unwrap();
    p.update_discrete_states().unwrap();
    p.enter_step_mode().unwrap();
    // The C functions.
    let c = instantiate(env, true, true);
    assert!(!c.is_null(), "{:?}", messages(env as usize));
    unsafe {
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(fmi3ExitInitializationMode(c), OK);
        assert_eq!(update(c), OK);
        assert_eq!(fmi3EnterStepMode(c), OK);
        for k in 0..6 {
            let t = k as f64 * H;
            let u = 0.5 + 0.25 * k as f64;
            assert_eq!(fmi3SetFloat64(c, &vr::U, 1, &u, 1), OK);
            p.set_float64(&[vr::U], &[u]).unwrap();
            assert_eq!(step(c, t), OK);
            p.do_step(t, H).unwrap();
            if k == 3 {
                assert_eq!(fmi3EnterEventMode(c), OK);
                assert_eq!(fmi3SetClock(c, &CYCLE_RESET, 1, &1u8), OK);
                let mut active = 0u8;
                assert_eq!(fmi3GetClock(c, &CYCLE_RESET, 1, &mut active), OK);
                assert_eq!(active, 1);
                assert_eq!(update(c), OK);
                assert_eq!(fmi3GetClock(c, &CYCLE_RESET, 1, &mut active), OK);
                assert_eq!(active, 0, "deactivated by fmi3UpdateDiscreteStates");
                assert_eq!(fmi3EnterStepMode(c), OK);
                p.enter_event_mode().unwrap();
                p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
                p.update_discrete_states().unwrap();
                p.enter_step_mode().unwrap();
            }
            let mut y = [0.0; 5];
            assert_eq!(
                fmi3GetFloat64(c, OUTPUTS.as_ptr(), 5, y.as_mut_ptr(), 5),
                OK
            );
            let mut z = [0.0; 5];
            p.get_float64(&OUTPUTS, &mut z).unwrap();
            assert_eq!(y.map(f64::to_bits), z.map(f64::to_bits), "step {k}");
            let mut r = [0i32];
            assert_eq!(fmi3GetInt32(c, &vr::RESETS, 1, r.as_mut_ptr(), 1), OK);
            assert_eq!(r[0], (k >= 3) as i32);
        }
        assert_eq!(fmi3Terminate(c), OK);
        fmi3FreeInstance(c);
    }
    // loggingOn = fmi3True: the one event, the reset, and no refusal.
    let m = messages(env as usize);
    assert_eq!(m.len(), 1, "{m:?}");
    assert_eq!((m[0].0, m[0].1.as_str()), (OK, "logEvents"));
    assert!(
        m[0].2.contains("cycle_reset") && m[0].2.contains("t = 0.00004"),
        "{}",
        m[0].2
    );
}

#[test]
fn refusals_reach_the_logger_with_the_environment() {
    static TAG: u8 = 2;
    let env = env(&TAG);
    let c = instantiate(env, true, true);
    unsafe {
        assert_eq!(step(c, 0.0), ERROR);
        let m = messages(env as usize);
        assert_eq!(m.len(), 1, "{m:?}");
        assert_eq!((m[0].0, m[0].1.as_str()), (ERROR, "logStatusError"));
        assert!(
            m[0].2
                .contains("[em_actuator] fmi3DoStep is not allowed in Instantiated"),
            "{}",
            m[0].2
        );
        // Terminated: a set is refused; fmi3Reset starts again.
        assert_eq!(fmi3SetFloat64(c, &vr::U, 1, &1.0, 1), ERROR);
        assert!(messages(env as usize)[1]
            .2
            .contains("fmi3SetFloat64 is not allowed in Terminated"));
        assert_eq!(fmi3Reset(c), OK);
        // A '#' in a message is doubled (2_3:126-127).
        let cat = CString::new("log#1").unwrap();
        assert_eq!(fmi3SetDebugLogging(c, 1, 1, &cat.as_ptr()), ERROR);
        assert!(messages(env as usize)[2]
            .2
            .contains("unknown log category 'log##1'"));
        // nCategories = 0 with NULL: every category off, and nothing is logged any more.
        assert_eq!(fmi3Reset(c), OK);
        assert_eq!(fmi3SetDebugLogging(c, 0, 0, null()), OK);
        assert_eq!(step(c, 0.0), ERROR);
        assert_eq!(messages(env as usize).len(), 3);
        fmi3FreeInstance(c);
    }
}

#[test]
fn null_and_foreign_pointers_are_refused() {
    static TAG: u8 = 3;
    let env = env(&TAG);
    unsafe {
        // No instance: fmi3Error without a crash; fmi3FreeInstance(NULL) is ignored (2_3:195).
        assert_eq!(fmi3Reset(null_mut()), ERROR);
        assert_eq!(step(null_mut(), 0.0), ERROR);
        fmi3FreeInstance(null_mut());
        let mut not_an_instance = [0u64; 64];
        let foreign = not_an_instance.as_mut_ptr() as Fmi3Instance;
        assert_eq!(fmi3Terminate(foreign), ERROR);
        fmi3FreeInstance(foreign);
        assert_eq!(
            not_an_instance, [0; 64],
            "a foreign pointer is not written to"
        );
        // A freed instance is refused.
        let c = instantiate(env, true, true);
        fmi3FreeInstance(c);
        assert_eq!(fmi3Reset(c), ERROR);
        // NULL arrays: fine with n = 0, refused with a reason otherwise.
        let c = instantiate(env, true, true);
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(fmi3GetFloat64(c, null(), 0, null_mut(), 0), OK);
        assert_eq!(fmi3GetFloat64(c, null(), 1, null_mut(), 1), ERROR);
        let m = messages(env as usize);
        assert!(
            m.last()
                .unwrap()
                .2
                .contains("fmi3GetFloat64: valueReferences is a NULL pointer (n = 1)"),
            "{m:?}"
        );
        assert_eq!(fmi3Reset(c), OK);
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(fmi3ExitInitializationMode(c), OK);
        let mut t = 0.0;
        let mut b = 0u8;
        assert_eq!(
            fmi3UpdateDiscreteStates(c, &mut b, &mut b, null_mut(), &mut b, &mut b, &mut t),
            ERROR
        );
        assert!(messages(env as usize)
            .last()
            .unwrap()
            .2
            .contains("nominalsOfContinuousStatesChanged is a NULL pointer"));
        // n values that cannot exist.
        assert_eq!(fmi3Reset(c), OK);
        assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), OK);
        let vrs = [vr::X];
        let mut y = 0.0;
        assert_eq!(
            fmi3GetFloat64(c, vrs.as_ptr(), usize::MAX, &mut y, 1),
            ERROR
        );
        assert!(messages(env as usize)
            .last()
            .unwrap()
            .2
            .contains("cannot exist"));
        // A NULL string in fmi3SetString is named.
        assert_eq!(fmi3Reset(c), OK);
        let strings = [null()];
        assert_eq!(
            fmi3SetString(c, vrs.as_ptr(), 1, strings.as_ptr(), 1),
            ERROR
        );
        assert!(messages(env as usize)
            .last()
            .unwrap()
            .2
            .contains("fmi3SetString: values[0] is a NULL pointer"));
        fmi3FreeInstance(c);
    }
}

#[test]
fn instantiation_failures_return_null_with_the_reason() {
    static TAG: u8 = 4;
    let env = env(&TAG);
    let name = CString::new("plant").unwrap();
    let wrong = CString::new("{not the token}").unwrap();
    unsafe {
        let c = fmi3InstantiateCoSimulation(
            name.as_ptr(),
            wrong.as_ptr(),
            null(),
            0,
            1,
            1,
            0,
            null(),
            0,
            env,
            Some(logger),
            None,
        );
        assert!(c.is_null());
        assert!(messages(env as usize)[0]
            .2
            .contains("instantiationToken '{not the token}'"));
        let c = fmi3InstantiateCoSimulation(
            name.as_ptr(),
            null(),
            null(),
            0,
            1,
            1,
            0,
            null(),
            0,
            env,
            Some(logger),
            None,
        );
        assert!(c.is_null());
        assert!(messages(env as usize)[1]
            .2
            .contains("instantiationToken is a NULL pointer"));
        let vrs = [vr::U];
        let token = CString::new(instantiation_token::<Plant>()).unwrap();
        let c = fmi3InstantiateCoSimulation(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            1,
            1,
            0,
            vrs.as_ptr(),
            1,
            env,
            Some(logger),
            None,
        );
        assert!(c.is_null());
        assert!(messages(env as usize)[2]
            .2
            .contains("intermediateUpdate = true"));
        // The plant has a clock: eventModeUsed = fmi3False is refused (2_3:90).
        assert!(instantiate(env, false, true).is_null());
        assert!(messages(env as usize)[3]
            .2
            .contains("eventModeUsed = fmi3False"));
        // Model Exchange: a wrong token is refused as for Co-Simulation; the right one gives an
        // instance (plant_me.rs runs it).
        let wrong = CString::new("{00000000-0000-0000-0000-000000000000}").unwrap();
        let c = fmi3InstantiateModelExchange(
            name.as_ptr(),
            wrong.as_ptr(),
            null(),
            0,
            1,
            env,
            Some(logger),
        );
        assert!(c.is_null());
        assert!(messages(env as usize)[4]
            .2
            .contains("fmi3InstantiateModelExchange: instantiationToken"));
        let c = fmi3InstantiateModelExchange(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            1,
            env,
            Some(logger),
        );
        assert!(!c.is_null());
        fmi3FreeInstance(c);
        let c = fmi3InstantiateScheduledExecution(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            1,
            env,
            Some(logger),
            None,
            None,
            None,
        );
        assert!(c.is_null());
        assert!(messages(env as usize)[5]
            .2
            .contains("not Scheduled Execution"));
        // loggingOn = fmi3False: NULL, and the logger is not called.
        assert!(instantiate(env, false, false).is_null());
        assert_eq!(messages(env as usize).len(), 6);
        // No logger at all: NULL, no crash.
        let c = fmi3InstantiateCoSimulation(
            name.as_ptr(),
            wrong.as_ptr(),
            null(),
            0,
            1,
            1,
            0,
            null(),
            0,
            env,
            None,
            None,
        );
        assert!(c.is_null());
    }
    assert_eq!(ffi::get_version(), c"3.0".as_ptr());
    assert_eq!(unsafe { CStr::from_ptr(fmi3GetVersion()) }, c"3.0");
}

/// A model whose step panics when its input is 13 (and fails with a Discard when it is 7).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Panicky;

const PANICKY_VARS: &[Variable] = &[
    Variable::input(0, "u", 0.0, "V", "Input"),
    Variable::output(1, "y", "V", "Output"),
];

impl Model for Panicky {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "panicky",
        model_name: "panicky",
        description: "A model that panics",
        author: "tests",
        version: "0",
        variables: PANICKY_VARS,
        capabilities: Capabilities {
            can_interpolate_inputs: false,
            max_output_derivative_order: 0,
        },
        default_experiment: DefaultExperiment {
            start_time: 0.0,
            stop_time: 1.0,
            tolerance: 1e-6,
            step_size: 1e-3,
        },
        extra_log_categories: &[],
        documentation_html: "<p>test</p>",
    };
    fn new(_: &Values) -> Self {
        Panicky
    }
    fn initialize(&mut self, _: &mut Values, _: f64) -> Result<(), String> {
        Ok(())
    }
    fn do_step(
        &mut self,
        values: &mut Values,
        inputs: &[InputPolynomial],
        _: f64,
        _: f64,
        _: &dyn EventLog,
    ) -> Result<(), StepError> {
        let u = inputs[0].value;
        if u == 13.0 {
            panic!("unlucky input {u}");
        }
        if u == 7.0 {
            return Err(StepError::Discard("seven".into()));
        }
        values.set_r(1, 2.0 * u);
        Ok(())
    }
    fn check_restored(&self, values: &Values, _: bool) -> Result<Values, String> {
        Ok(values.clone())
    }
}

#[test]
fn a_panic_in_the_model_is_fmi3_error_and_terminated_not_a_crash() {
    static TAG: u8 = 5;
    let env = env(&TAG);
    let name = CString::new("p").unwrap();
    let token = CString::new(instantiation_token::<Panicky>()).unwrap();
    unsafe {
        let c = ffi::instantiate_co_simulation::<Panicky>(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            1,
            0,
            0,
            null(),
            0,
            env,
            Some(logger),
            None,
        );
        assert!(!c.is_null());
        assert_eq!(
            ffi::enter_initialization_mode::<Panicky>(c, 0, 0.0, 0.0, 0, 0.0),
            OK
        );
        assert_eq!(ffi::exit_initialization_mode::<Panicky>(c), OK);
        let (mut a, mut b, mut d, mut t) = (0u8, 0u8, 0u8, 0.0);
        assert_eq!(ffi::set_float64::<Panicky>(c, &0, 1, &7.0, 1), OK);
        assert_eq!(
            ffi::do_step::<Panicky>(c, 0.0, 0.1, 0, &mut a, &mut b, &mut d, &mut t),
            DISCARD
        );
        assert!(messages(env as usize).last().unwrap().2.contains("seven"));
        assert_eq!(
            ffi::set_float64::<Panicky>(c, &0, 1, &13.0, 1),
            OK,
            "Discard kept Step Mode"
        );
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(|_| {}));
        let s = ffi::do_step::<Panicky>(c, 0.0, 0.1, 0, &mut a, &mut b, &mut d, &mut t);
        std::panic::set_hook(prev);
        assert_eq!(s, ERROR);
        let m = messages(env as usize);
        let last = &m.last().unwrap().2;
        assert!(
            last.contains("[panicky] fmi3DoStep: internal error (panic): unlucky input 13"),
            "{last}"
        );
        // Terminated: getters work, steps do not, and a reset recovers.
        let mut y = 0.0;
        assert_eq!(ffi::get_float64::<Panicky>(c, &1, 1, &mut y, 1), OK);
        assert_eq!(
            ffi::do_step::<Panicky>(c, 0.0, 0.1, 0, &mut a, &mut b, &mut d, &mut t),
            ERROR
        );
        assert_eq!(ffi::reset::<Panicky>(c), OK);
        // The plant's exported functions refuse the other model's instance (another magic).
        assert_eq!(fmi3Reset(c), ERROR);
        ffi::free_instance::<Panicky>(c);
    }
}

/// The 75 functions of `headers/fmi3Functions.h` at FMI 3.0.2.
const HEADER: &[&str] = &[
    "fmi3ActivateModelPartition",
    "fmi3CompletedIntegratorStep",
    "fmi3DeserializeFMUState",
    "fmi3DoStep",
    "fmi3EnterConfigurationMode",
    "fmi3EnterContinuousTimeMode",
    "fmi3EnterEventMode",
    "fmi3EnterInitializationMode",
    "fmi3EnterStepMode",
    "fmi3EvaluateDiscreteStates",
    "fmi3ExitConfigurationMode",
    "fmi3ExitInitializationMode",
    "fmi3FreeFMUState",
    "fmi3FreeInstance",
    "fmi3GetAdjointDerivative",
    "fmi3GetBinary",
    "fmi3GetBoolean",
    "fmi3GetClock",
    "fmi3GetContinuousStateDerivatives",
    "fmi3GetContinuousStates",
    "fmi3GetDirectionalDerivative",
    "fmi3GetEventIndicators",
    "fmi3GetFMUState",
    "fmi3GetFloat32",
    "fmi3GetFloat64",
    "fmi3GetInt16",
    "fmi3GetInt32",
    "fmi3GetInt64",
    "fmi3GetInt8",
    "fmi3GetIntervalDecimal",
    "fmi3GetIntervalFraction",
    "fmi3GetNominalsOfContinuousStates",
    "fmi3GetNumberOfContinuousStates",
    "fmi3GetNumberOfEventIndicators",
    "fmi3GetNumberOfVariableDependencies",
    "fmi3GetOutputDerivatives",
    "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction",
    "fmi3GetString",
    "fmi3GetUInt16",
    "fmi3GetUInt32",
    "fmi3GetUInt64",
    "fmi3GetUInt8",
    "fmi3GetVariableDependencies",
    "fmi3GetVersion",
    "fmi3InstantiateCoSimulation",
    "fmi3InstantiateModelExchange",
    "fmi3InstantiateScheduledExecution",
    "fmi3Reset",
    "fmi3SerializeFMUState",
    "fmi3SerializedFMUStateSize",
    "fmi3SetBinary",
    "fmi3SetBoolean",
    "fmi3SetClock",
    "fmi3SetContinuousStates",
    "fmi3SetDebugLogging",
    "fmi3SetFMUState",
    "fmi3SetFloat32",
    "fmi3SetFloat64",
    "fmi3SetInt16",
    "fmi3SetInt32",
    "fmi3SetInt64",
    "fmi3SetInt8",
    "fmi3SetIntervalDecimal",
    "fmi3SetIntervalFraction",
    "fmi3SetShiftDecimal",
    "fmi3SetShiftFraction",
    "fmi3SetString",
    "fmi3SetTime",
    "fmi3SetUInt16",
    "fmi3SetUInt32",
    "fmi3SetUInt64",
    "fmi3SetUInt8",
    "fmi3Terminate",
    "fmi3UpdateDiscreteStates",
];

#[test]
fn the_exported_functions_are_the_functions_of_the_header() {
    assert_eq!(HEADER.len(), 75);
    for name in ffi::EXPORTED {
        assert!(HEADER.contains(name), "{name} is not in fmi3Functions.h");
    }
    let mut sorted = ffi::EXPORTED.to_vec();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), ffi::EXPORTED.len(), "a name twice");
    assert_eq!(ffi::EXPORTED.len(), 75, "every function of the header");
}

/// The state a case starts in.
#[derive(Clone, Copy)]
enum Start {
    Init,
    Event,
    Step,
}

unsafe fn started(env: *mut c_void, start: Start) -> Fmi3Instance {
    let c = instantiate(env, true, true);
    assert_eq!(fmi3EnterInitializationMode(c, 0, 0.0, 0.0, 0, 0.0), OK);
    if let Start::Init = start {
        return c;
    }
    assert_eq!(fmi3ExitInitializationMode(c), OK);
    if let Start::Event = start {
        return c;
    }
    assert_eq!(update(c), OK);
    assert_eq!(fmi3EnterStepMode(c), OK);
    c
}

type Case = (Start, unsafe fn(Fmi3Instance) -> c_int, &'static str);

const NOT_OFFERED: &[Case] = &[
    (Start::Step, |c| unsafe { fmi3GetFloat32(c, &vr::U, 1, &mut 0.0, 1) }, "fmi3GetFloat32: value reference {} is 'u', a Float64 variable, not Float32"),
    (Start::Step, |c| unsafe { fmi3SetInt64(c, &vr::CYCLE, 1, &1, 1) }, "fmi3SetInt64: value reference {} is 'cycle', a Int32 variable, not Int64"),
    (Start::Step, |c| unsafe { fmi3GetUInt8(c, &CYCLE_RESET, 1, &mut 0, 1) }, "fmi3GetUInt8: value reference {} is 'cycle_reset', a Clock, not UInt8"),
    (Start::Step, |c| unsafe { fmi3GetBinary(c, &vr::U, 1, &mut 0, &mut null(), 1) }, "fmi3GetBinary: value reference {} is 'u', a Float64 variable, not Binary"),
    (Start::Step, |c| unsafe { fmi3GetDirectionalDerivative(c, &vr::X, 1, &vr::U, 1, &1.0, 1, &mut 0.0, 1) }, "fmi3GetDirectionalDerivative: this FMU does not provide directional or adjoint derivatives"),
    (Start::Step, |c| unsafe { fmi3GetAdjointDerivative(c, &vr::X, 1, &vr::U, 1, &1.0, 1, &mut 0.0, 1) }, "fmi3GetAdjointDerivative: this FMU does not provide"),
    (Start::Step, |c| unsafe { fmi3EnterConfigurationMode(c) }, "fmi3EnterConfigurationMode: this FMU has no structural parameters"),
    (Start::Event, |c| unsafe { fmi3EnterConfigurationMode(c) }, "fmi3EnterConfigurationMode is not allowed in Event Mode"),
    (Start::Step, |c| unsafe { fmi3ExitConfigurationMode(c) }, "fmi3ExitConfigurationMode: this FMU is never in Configuration or Reconfiguration Mode"),
    (Start::Step, |c| unsafe { fmi3GetNumberOfVariableDependencies(c, vr::X, &mut 0) }, "fmi3GetNumberOfVariableDependencies: this FMU does not provide per-element dependencies"),
    (Start::Step, |c| unsafe { fmi3GetVariableDependencies(c, vr::X, null_mut(), null_mut(), null_mut(), null_mut(), 0) }, "fmi3GetVariableDependencies: this FMU does not provide per-element dependencies"),
    (Start::Event, |c| unsafe { fmi3GetIntervalDecimal(c, &CYCLE_RESET, 1, &mut 0.0, &mut 0) }, "fmi3GetIntervalDecimal: clock 'cycle_reset' is triggered"),
    (Start::Step, |c| unsafe { fmi3GetIntervalDecimal(c, &CYCLE_RESET, 1, &mut 0.0, &mut 0) }, "fmi3GetIntervalDecimal is not allowed in Step Mode"),
    (Start::Init, |c| unsafe { fmi3GetIntervalFraction(c, &CYCLE_RESET, 1, &mut 0, &mut 0, &mut 0) }, "fmi3GetIntervalFraction: clock 'cycle_reset' is triggered"),
    (Start::Init, |c| unsafe { fmi3GetShiftDecimal(c, &CYCLE_RESET, 1, &mut 0.0) }, "fmi3GetShiftDecimal: clock 'cycle_reset' is triggered"),
    (Start::Init, |c| unsafe { fmi3GetShiftFraction(c, &CYCLE_RESET, 1, &mut 0, &mut 0) }, "fmi3GetShiftFraction: clock 'cycle_reset' is triggered"),
    (Start::Init, |c| unsafe { fmi3SetIntervalDecimal(c, &vr::U, 1, &1.0) }, "fmi3SetIntervalDecimal: value reference {} is 'u', a Float64 variable, not a Clock"),
    (Start::Init, |c| unsafe { fmi3SetIntervalFraction(c, &CYCLE_RESET, 1, &1, &1) }, "fmi3SetIntervalFraction: clock 'cycle_reset' is triggered"),
    (Start::Init, |c| unsafe { fmi3SetShiftDecimal(c, &CYCLE_RESET, 1, &1.0) }, "fmi3SetShiftDecimal: clock 'cycle_reset' is triggered"),
    (Start::Event, |c| unsafe { fmi3SetShiftFraction(c, &CYCLE_RESET, 1, &1, &1) }, "fmi3SetShiftFraction is not allowed in Event Mode"),
    (Start::Event, |c| unsafe { fmi3EvaluateDiscreteStates(c) }, "fmi3EvaluateDiscreteStates: this FMU does not provide it"),
    (Start::Event, |c| unsafe { fmi3EnterContinuousTimeMode(c) }, "fmi3EnterContinuousTimeMode is not a function of FMI 3.0 Co-Simulation"),
    (Start::Step, |c| unsafe { fmi3CompletedIntegratorStep(c, 0, &mut 0, &mut 0) }, "fmi3CompletedIntegratorStep is not a function of FMI 3.0 Co-Simulation"),
    (Start::Step, |c| unsafe { fmi3SetTime(c, 0.0) }, "fmi3SetTime is not a function of FMI 3.0 Co-Simulation"),
    (Start::Step, |c| unsafe { fmi3SetContinuousStates(c, &0.0, 1) }, "fmi3SetContinuousStates is not a function of FMI 3.0 Co-Simulation"),
    (Start::Step, |c| unsafe { fmi3GetContinuousStateDerivatives(c, &mut 0.0, 1) }, "fmi3GetContinuousStateDerivatives is not a function"),
    (Start::Step, |c| unsafe { fmi3GetEventIndicators(c, &mut 0.0, 1) }, "fmi3GetEventIndicators is not a function"),
    (Start::Step, |c| unsafe { fmi3GetContinuousStates(c, &mut 0.0, 1) }, "fmi3GetContinuousStates is not a function"),
    (Start::Step, |c| unsafe { fmi3GetNominalsOfContinuousStates(c, &mut 0.0, 1) }, "fmi3GetNominalsOfContinuousStates is not a function"),
    (Start::Init, |c| unsafe { fmi3GetNumberOfEventIndicators(c, &mut 0) }, "fmi3GetNumberOfEventIndicators is not a function"),
    (Start::Init, |c| unsafe { fmi3GetNumberOfContinuousStates(c, &mut 0) }, "fmi3GetNumberOfContinuousStates is not a function"),
    (Start::Step, |c| unsafe { fmi3ActivateModelPartition(c, CYCLE_RESET, 0.0) }, "fmi3ActivateModelPartition is not a function of FMI 3.0 Co-Simulation"),
];

#[test]
fn every_function_not_offered_is_refused_with_its_reason() {
    static TAG: u8 = 6;
    let env = env(&TAG);
    for (n, &(start, call, reason)) in NOT_OFFERED.iter().enumerate() {
        unsafe {
            let c = started(env, start);
            let before = messages(env as usize).len();
            assert_eq!(call(c), ERROR, "case {n}: {reason}");
            let m = messages(env as usize);
            assert_eq!(m.len(), before + 1, "case {n}: one message");
            let (status, category, message) = &m[before];
            assert_eq!(
                (*status, category.as_str()),
                (ERROR, "logStatusError"),
                "case {n}"
            );
            assert!(
                message.starts_with("[em_actuator] fmi3"),
                "case {n}: {message}"
            );
            // "{}" in a reason stands for a number (a value reference).
            for part in reason.split("{}") {
                assert!(
                    message.contains(part),
                    "case {n}: '{part}' not in: {message}"
                );
            }
            // fmi3Error: Terminated, where a step is refused.
            assert_eq!(step(c, 0.0), ERROR, "case {n}");
            assert!(messages(env as usize)
                .last()
                .unwrap()
                .2
                .contains("not allowed in Terminated"));
            fmi3FreeInstance(c);
        }
    }
    // With no value references or no FMU state there is nothing to refuse.
    unsafe {
        let c = started(env, Start::Step);
        assert_eq!(fmi3GetFloat32(c, null(), 0, null_mut(), 0), OK);
        assert_eq!(fmi3SetBinary(c, null(), 0, null(), null(), 0), OK);
        assert_eq!(fmi3FreeFMUState(c, null_mut()), OK);
        assert_eq!(fmi3FreeFMUState(c, &mut null_mut()), OK);
        assert_eq!(step(c, 0.0), OK);
        fmi3FreeInstance(c);
    }
}

/// The last message logged with `env`.
fn last_message(env: *mut c_void) -> String {
    messages(env as usize)
        .last()
        .map(|m| m.2.clone())
        .unwrap_or_default()
}

/// Steps from `t` with a voltage per step; x, v, i (bits) after each.
unsafe fn steps(c: Fmi3Instance, t0: f64, n: usize) -> Vec<[u64; 3]> {
    let mut out = vec![];
    let mut t = t0;
    for k in 0..n {
        let u = 4.0 + (k as f64).sin();
        assert_eq!(fmi3SetFloat64(c, &vr::U, 1, &u, 1), OK);
        assert_eq!(step(c, t), OK);
        t += H;
        let mut y = [0.0; 3];
        assert_eq!(
            fmi3GetFloat64(c, [vr::X, vr::V, vr::I].as_ptr(), 3, y.as_mut_ptr(), 3),
            OK
        );
        out.push(y.map(f64::to_bits));
    }
    out
}

#[test]
fn fmu_states_through_the_c_functions_round_trip_and_refuse_what_is_not_theirs() {
    static TAG: u8 = 8;
    let env = env(&TAG);
    unsafe {
        let c = started(env, Start::Step);
        steps(c, 0.0, 4);
        let mut s: *mut c_void = null_mut();
        assert_eq!(fmi3GetFMUState(c, &mut s), OK);
        assert!(!s.is_null());
        let mut size = 0usize;
        assert_eq!(fmi3SerializedFMUStateSize(c, s, &mut size), OK);
        assert!(size > 100, "{size}");
        let mut bytes = vec![0u8; size];
        assert_eq!(fmi3SerializeFMUState(c, s, bytes.as_mut_ptr(), size), OK);
        let reference = steps(c, 4.0 * H, 5);
        // Overwriting the given state, then setting it: the run repeats bit for bit.
        assert_eq!(fmi3SetFMUState(c, s), OK);
        assert_eq!(steps(c, 4.0 * H, 5), reference);
        // Another instance, from the bytes: the same.
        let c2 = started(env, Start::Init);
        let mut s2: *mut c_void = null_mut();
        assert_eq!(
            fmi3DeserializeFMUState(c2, bytes.as_ptr(), size, &mut s2),
            OK
        );
        assert_eq!(fmi3SetFMUState(c2, s2), OK);
        assert_eq!(steps(c2, 4.0 * H, 5), reference);
        // Into an existing state (overwritten).
        let before = s2;
        assert_eq!(
            fmi3DeserializeFMUState(c2, bytes.as_ptr(), size, &mut s2),
            OK
        );
        assert_eq!(s2, before);
        assert_eq!(fmi3GetFMUState(c2, &mut s2), OK);
        assert_eq!(s2, before);
        // Freed: NULL afterwards, and the old pointer is no state any more.
        assert_eq!(fmi3FreeFMUState(c2, &mut s2), OK);
        assert!(s2.is_null());
        assert_eq!(fmi3SetFMUState(c2, before), ERROR);
        assert!(
            last_message(env).contains("is not an FMU state of this FMU"),
            "{}",
            last_message(env)
        );
        // From Terminated (after the error) a state brings the instance back.
        assert_eq!(fmi3SetFMUState(c2, s), OK);
        assert_eq!(steps(c2, 4.0 * H, 1), reference[..1]);
        // An instance pointer is not a state; a buffer too small is refused.
        assert_eq!(fmi3SetFMUState(c2, c), ERROR);
        assert!(last_message(env).contains("is not an FMU state of this FMU"));
        assert_eq!(fmi3SetFMUState(c2, s), OK);
        assert_eq!(
            fmi3SerializeFMUState(c2, s, bytes.as_mut_ptr(), size - 1),
            ERROR
        );
        assert!(
            last_message(env).contains("smaller than the"),
            "{}",
            last_message(env)
        );
        // NULL pointers, named.
        assert_eq!(fmi3SetFMUState(c2, s), OK);
        let mut s2: *mut c_void = null_mut();
        let s2p: *mut *mut c_void = &mut s2;
        let sp = s;
        let bp = bytes.as_ptr();
        let calls: [(&dyn Fn() -> c_int, &str); 6] = [
            (
                &|| fmi3GetFMUState(c2, null_mut()),
                "fmi3GetFMUState: FMUState is a NULL pointer",
            ),
            (
                &|| fmi3SetFMUState(c2, null_mut()),
                "fmi3SetFMUState: FMUState is a NULL pointer",
            ),
            (
                &|| fmi3SerializedFMUStateSize(c2, sp, null_mut()),
                "fmi3SerializedFMUStateSize: size is a NULL pointer",
            ),
            (
                &|| fmi3SerializeFMUState(c2, sp, null_mut(), size),
                "fmi3SerializeFMUState: serializedState is a NULL pointer",
            ),
            (
                &|| fmi3DeserializeFMUState(c2, null(), size, s2p),
                "fmi3DeserializeFMUState: serializedState is a NULL pointer",
            ),
            (
                &|| fmi3DeserializeFMUState(c2, bp, size, null_mut()),
                "fmi3DeserializeFMUState: FMUState is a NULL pointer",
            ),
        ];
        for (call, name) in calls {
            assert_eq!(call(), ERROR, "{name}");
            assert!(
                last_message(env).contains(name),
                "{name}: {}",
                last_message(env)
            );
            assert_eq!(fmi3SetFMUState(c2, s), OK);
        }
        // A tampered byte: refused with the reason, the state given untouched.
        let text = String::from_utf8(bytes.clone()).unwrap();
        let bad = text.replace("\"update_needed\":false", "\"update_needed\":true ");
        assert_ne!(bad, text);
        let bad = bad.into_bytes();
        let mut s3 = null_mut();
        assert_eq!(
            fmi3DeserializeFMUState(c2, bad.as_ptr(), bad.len(), &mut s3),
            ERROR
        );
        assert!(s3.is_null());
        assert!(
            last_message(env).contains(
                "fmi3DeserializeFMUState: the state is refused: update_needed in Step Mode"
            ),
            "{}",
            last_message(env)
        );
        assert_eq!(fmi3FreeFMUState(c2, &mut s), OK);
        fmi3FreeInstance(c);
        fmi3FreeInstance(c2);
    }
}

#[test]
fn export_fmi3_defines_every_function_of_the_header() {
    // Each entry names a function the macro defined (a name it lacks does not compile).
    let defined: &[(&str, usize)] = &[
        (
            "fmi3ActivateModelPartition",
            fmi3ActivateModelPartition as *const () as usize,
        ),
        (
            "fmi3CompletedIntegratorStep",
            fmi3CompletedIntegratorStep as *const () as usize,
        ),
        (
            "fmi3DeserializeFMUState",
            fmi3DeserializeFMUState as *const () as usize,
        ),
        ("fmi3DoStep", fmi3DoStep as *const () as usize),
        (
            "fmi3EnterConfigurationMode",
            fmi3EnterConfigurationMode as *const () as usize,
        ),
        (
            "fmi3EnterContinuousTimeMode",
            fmi3EnterContinuousTimeMode as *const () as usize,
        ),
        (
            "fmi3EnterEventMode",
            fmi3EnterEventMode as *const () as usize,
        ),
        (
            "fmi3EnterInitializationMode",
            fmi3EnterInitializationMode as *const () as usize,
        ),
        ("fmi3EnterStepMode", fmi3EnterStepMode as *const () as usize),
        (
            "fmi3EvaluateDiscreteStates",
            fmi3EvaluateDiscreteStates as *const () as usize,
        ),
        (
            "fmi3ExitConfigurationMode",
            fmi3ExitConfigurationMode as *const () as usize,
        ),
        (
            "fmi3ExitInitializationMode",
            fmi3ExitInitializationMode as *const () as usize,
        ),
        ("fmi3FreeFMUState", fmi3FreeFMUState as *const () as usize),
        ("fmi3FreeInstance", fmi3FreeInstance as *const () as usize),
        (
            "fmi3GetAdjointDerivative",
            fmi3GetAdjointDerivative as *const () as usize,
        ),
        ("fmi3GetBinary", fmi3GetBinary as *const () as usize),
        ("fmi3GetBoolean", fmi3GetBoolean as *const () as usize),
        ("fmi3GetClock", fmi3GetClock as *const () as usize),
        (
            "fmi3GetContinuousStateDerivatives",
            fmi3GetContinuousStateDerivatives as *const () as usize,
        ),
        (
            "fmi3GetContinuousStates",
            fmi3GetContinuousStates as *const () as usize,
        ),
        (
            "fmi3GetDirectionalDerivative",
            fmi3GetDirectionalDerivative as *const () as usize,
        ),
        (
            "fmi3GetEventIndicators",
            fmi3GetEventIndicators as *const () as usize,
        ),
        ("fmi3GetFMUState", fmi3GetFMUState as *const () as usize),
        ("fmi3GetFloat32", fmi3GetFloat32 as *const () as usize),
        ("fmi3GetFloat64", fmi3GetFloat64 as *const () as usize),
        ("fmi3GetInt16", fmi3GetInt16 as *const () as usize),
        ("fmi3GetInt32", fmi3GetInt32 as *const () as usize),
        ("fmi3GetInt64", fmi3GetInt64 as *const () as usize),
        ("fmi3GetInt8", fmi3GetInt8 as *const () as usize),
        (
            "fmi3GetIntervalDecimal",
            fmi3GetIntervalDecimal as *const () as usize,
        ),
        (
            "fmi3GetIntervalFraction",
            fmi3GetIntervalFraction as *const () as usize,
        ),
        (
            "fmi3GetNominalsOfContinuousStates",
            fmi3GetNominalsOfContinuousStates as *const () as usize,
        ),
        (
            "fmi3GetNumberOfContinuousStates",
            fmi3GetNumberOfContinuousStates as *const () as usize,
        ),
        (
            "fmi3GetNumberOfEventIndicators",
            fmi3GetNumberOfEventIndicators as *const () as usize,
        ),
        (
            "fmi3GetNumberOfVariableDependencies",
            fmi3GetNumberOfVariableDependencies as *const () as usize,
        ),
        (
            "fmi3GetOutputDerivatives",
            fmi3GetOutputDerivatives as *const () as usize,
        ),
        (
            "fmi3GetShiftDecimal",
            fmi3GetShiftDecimal as *const () as usize,
        ),
        (
            "fmi3GetShiftFraction",
            fmi3GetShiftFraction as *const () as usize,
        ),
        ("fmi3GetString", fmi3GetString as *const () as usize),
        ("fmi3GetUInt16", fmi3GetUInt16 as *const () as usize),
        ("fmi3GetUInt32", fmi3GetUInt32 as *const () as usize),
        ("fmi3GetUInt64", fmi3GetUInt64 as *const () as usize),
        ("fmi3GetUInt8", fmi3GetUInt8 as *const () as usize),
        (
            "fmi3GetVariableDependencies",
            fmi3GetVariableDependencies as *const () as usize,
        ),
        ("fmi3GetVersion", fmi3GetVersion as *const () as usize),
        (
            "fmi3InstantiateCoSimulation",
            fmi3InstantiateCoSimulation as *const () as usize,
        ),
        (
            "fmi3InstantiateModelExchange",
            fmi3InstantiateModelExchange as *const () as usize,
        ),
        (
            "fmi3InstantiateScheduledExecution",
            fmi3InstantiateScheduledExecution as *const () as usize,
        ),
        ("fmi3Reset", fmi3Reset as *const () as usize),
        (
            "fmi3SerializeFMUState",
            fmi3SerializeFMUState as *const () as usize,
        ),
        (
            "fmi3SerializedFMUStateSize",
            fmi3SerializedFMUStateSize as *const () as usize,
        ),
        ("fmi3SetBinary", fmi3SetBinary as *const () as usize),
        ("fmi3SetBoolean", fmi3SetBoolean as *const () as usize),
        ("fmi3SetClock", fmi3SetClock as *const () as usize),
        (
            "fmi3SetContinuousStates",
            fmi3SetContinuousStates as *const () as usize,
        ),
        (
            "fmi3SetDebugLogging",
            fmi3SetDebugLogging as *const () as usize,
        ),
        ("fmi3SetFMUState", fmi3SetFMUState as *const () as usize),
        ("fmi3SetFloat32", fmi3SetFloat32 as *const () as usize),
        ("fmi3SetFloat64", fmi3SetFloat64 as *const () as usize),
        ("fmi3SetInt16", fmi3SetInt16 as *const () as usize),
        ("fmi3SetInt32", fmi3SetInt32 as *const () as usize),
        ("fmi3SetInt64", fmi3SetInt64 as *const () as usize),
        ("fmi3SetInt8", fmi3SetInt8 as *const () as usize),
        (
            "fmi3SetIntervalDecimal",
            fmi3SetIntervalDecimal as *const () as usize,
        ),
        (
            "fmi3SetIntervalFraction",
            fmi3SetIntervalFraction as *const () as usize,
        ),
        (
            "fmi3SetShiftDecimal",
            fmi3SetShiftDecimal as *const () as usize,
        ),
        (
            "fmi3SetShiftFraction",
            fmi3SetShiftFraction as *const () as usize,
        ),
        ("fmi3SetString", fmi3SetString as *const () as usize),
        ("fmi3SetTime", fmi3SetTime as *const () as usize),
        ("fmi3SetUInt16", fmi3SetUInt16 as *const () as usize),
        ("fmi3SetUInt32", fmi3SetUInt32 as *const () as usize),
        ("fmi3SetUInt64", fmi3SetUInt64 as *const () as usize),
        ("fmi3SetUInt8", fmi3SetUInt8 as *const () as usize),
        ("fmi3Terminate", fmi3Terminate as *const () as usize),
        (
            "fmi3UpdateDiscreteStates",
            fmi3UpdateDiscreteStates as *const () as usize,
        ),
    ];
    let names: Vec<&str> = defined.iter().map(|d| d.0).collect();
    assert_eq!(names, HEADER);
    let mut exported = ffi::EXPORTED.to_vec();
    exported.sort();
    assert_eq!(exported, HEADER);
    assert!(defined.iter().all(|d| d.1 != 0));
}
