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
        let c = fmi3InstantiateModelExchange(
            name.as_ptr(),
            token.as_ptr(),
            null(),
            0,
            1,
            env,
            Some(logger),
        );
        assert!(c.is_null());
        assert!(messages(env as usize)[4]
            .2
            .contains("fmi3InstantiateModelExchange: this FMU offers FMI 3.0 Co-Simulation only"));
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
fn the_exported_functions_are_functions_of_the_header() {
    assert_eq!(HEADER.len(), 75);
    for name in ffi::EXPORTED {
        assert!(HEADER.contains(name), "{name} is not in fmi3Functions.h");
    }
    let mut sorted = ffi::EXPORTED.to_vec();
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted.len(), ffi::EXPORTED.len(), "a name twice");
    assert_eq!(ffi::EXPORTED.len(), 25);
}
