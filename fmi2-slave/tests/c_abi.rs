//! The C ABI (fmi2_slave::ffi) for the test model: pointers, the logger callback, panics,
//! status queries and FMU states through the C functions.

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;

use crate::common::*;
use fmi2_slave::ffi::{
    self, Fmi2CallbackFunctions, Fmi2Component, Fmi2FmuState, Fmi2Logger, Fmi2String,
};
use fmi2_slave::{EventLog, InputPolynomial, Model, ModelInfo, StepError, Values};
use serde::{Deserialize, Serialize};

type M = TestModel;

const OK: c_int = 0;
const DISCARD: c_int = 2;
const ERROR: c_int = 3;

#[derive(Debug, Clone)]
struct Entry {
    instance: String,
    status: c_int,
    category: Option<String>,
    /// The message argument as received (a printf format string).
    raw: String,
    /// The message after printf formatting (None if the raw text was not a safe format string,
    /// i.e. contained a '%' that is not part of "%%").
    formatted: Option<String>,
    env: usize,
}

#[derive(Default)]
struct Record {
    entries: Mutex<Vec<Entry>>,
}

impl Record {
    fn all(&self) -> Vec<Entry> {
        self.entries.lock().unwrap().clone()
    }
    fn last(&self) -> Entry {
        self.entries
            .lock()
            .unwrap()
            .last()
            .cloned()
            .expect("nothing logged")
    }
    fn count(&self) -> usize {
        self.entries.lock().unwrap().len()
    }
}

extern "C" {
    fn snprintf(buf: *mut c_char, n: usize, format: *const c_char, ...) -> c_int;
}

unsafe fn opt_str(p: *const c_char) -> Option<String> {
    (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned())
}

/// The logger callback. `fmi2CallbackLogger` is C-variadic; a variadic function cannot be
/// defined in stable Rust, so this has the five fixed parameters and is called through the
/// variadic pointer type. The FMU passes no variadic arguments (its message is pre-formatted,
/// with '%' escaped), and on the C calling conventions of the supported targets the fixed
/// arguments of a variadic call are passed exactly like those of a non-variadic one.
unsafe extern "C" fn record_logger(
    env: *mut c_void,
    instance: Fmi2String,
    status: c_int,
    category: Fmi2String,
    message: Fmi2String,
) {
    let rec = &*(env as *const Record);
    let raw = opt_str(message).unwrap_or_default();
    // Format the message as a printf-based logger would, but only if it is safe to do so
    // (every '%' doubled): an unescaped conversion would read arguments that do not exist.
    let safe = {
        let b = raw.as_bytes();
        let mut k = 0;
        let mut ok = true;
        while k < b.len() {
            if b[k] == b'%' {
                if k + 1 < b.len() && b[k + 1] == b'%' {
                    k += 2;
                    continue;
                }
                ok = false;
                break;
            }
            k += 1;
        }
        ok
    };
    let formatted = safe.then(|| {
        let mut buf = vec![0 as c_char; raw.len() + 16];
        let n = snprintf(buf.as_mut_ptr(), buf.len(), message);
        assert!(n >= 0 && (n as usize) < buf.len());
        CStr::from_ptr(buf.as_ptr()).to_string_lossy().into_owned()
    });
    rec.entries.lock().unwrap().push(Entry {
        instance: opt_str(instance).unwrap_or_default(),
        status,
        category: opt_str(category),
        raw,
        formatted,
        env: env as usize,
    });
}

fn logger() -> Fmi2Logger {
    type Fixed = unsafe extern "C" fn(*mut c_void, Fmi2String, c_int, Fmi2String, Fmi2String);
    // SAFETY: see `record_logger`.
    unsafe { std::mem::transmute::<Fixed, Fmi2Logger>(record_logger) }
}

fn callbacks(rec: &Record) -> Fmi2CallbackFunctions {
    Fmi2CallbackFunctions {
        logger: Some(logger()),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: rec as *const Record as *mut c_void,
    }
}

fn cstr(s: &str) -> CString {
    CString::new(s).unwrap()
}

/// Instantiate the test model through the C ABI.
fn instantiate(rec: &Record) -> Fmi2Component {
    let name = cstr("c-abi");
    let g = cstr(&guid());
    let res = cstr("file:///tmp");
    let f = callbacks(rec);
    let c = unsafe { ffi::instantiate::<M>(name.as_ptr(), 1, g.as_ptr(), res.as_ptr(), &f, 0, 1) };
    // The strings and the callback struct are only valid during the call.
    drop((name, g, res, f));
    assert!(!c.is_null(), "{:?}", rec.all());
    c
}

/// Instantiated, initialized, in Step Mode at t = 0.
fn stepping_c(rec: &Record) -> Fmi2Component {
    let c = instantiate(rec);
    unsafe {
        assert_eq!(ffi::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(ffi::enter_initialization_mode::<M>(c), OK);
        assert_eq!(ffi::exit_initialization_mode::<M>(c), OK);
    }
    c
}

unsafe fn get_real(c: Fmi2Component, vr: c_uint) -> f64 {
    let mut v = f64::NAN;
    assert_eq!(ffi::get_real::<M>(c, &vr, 1, &mut v), OK);
    v
}

unsafe fn set_real(c: Fmi2Component, vr: c_uint, x: f64) -> c_int {
    ffi::set_real::<M>(c, &vr, 1, &x)
}

#[test]
fn platform_and_version() {
    unsafe {
        assert_eq!(
            CStr::from_ptr(ffi::get_types_platform()).to_str().unwrap(),
            "default"
        );
        assert_eq!(CStr::from_ptr(ffi::get_version()).to_str().unwrap(), "2.0");
    }
}

#[test]
fn instantiate_checks_its_arguments() {
    let rec = Record::default();
    let name = cstr("inst");
    let g = cstr(&guid());
    let f = callbacks(&rec);
    unsafe {
        // Wrong GUID: null, with the reason logged to this instance's environment.
        let wrong = cstr("{00000000-1111-2222-3333-444444444444}");
        let c = ffi::instantiate::<M>(name.as_ptr(), 1, wrong.as_ptr(), null(), &f, 0, 0);
        assert!(c.is_null());
        let e = rec.last();
        assert_eq!(e.status, ERROR);
        assert_eq!(e.instance, "inst");
        assert_eq!(e.category.as_deref(), Some("logStatusError"));
        assert_eq!(
            e.env, &rec as *const Record as usize,
            "componentEnvironment passed back unchanged"
        );
        assert!(
            e.raw.contains("GUID") && e.raw.contains("{00000000-1111-2222-3333-444444444444}"),
            "{}",
            e.raw
        );

        // Model Exchange is not offered by this model (it declares none); types beyond 0/1 are refused.
        let n = rec.count();
        assert!(ffi::instantiate::<M>(name.as_ptr(), 0, g.as_ptr(), null(), &f, 0, 0).is_null());
        assert_eq!(rec.count(), n + 1);
        assert!(
            rec.last().raw.contains(
                "fmi2ModelExchange (0) requested, this FMU supports only fmi2CoSimulation"
            ),
            "{}",
            rec.last().raw
        );
        assert!(ffi::instantiate::<M>(name.as_ptr(), 7, g.as_ptr(), null(), &f, 0, 0).is_null());
        assert!(rec.last().raw.contains("fmuType 7"), "{}", rec.last().raw);

        // Null pointers: instanceName, fmuGUID, functions. fmuResourceLocation may be null.
        assert!(ffi::instantiate::<M>(null(), 1, g.as_ptr(), null(), &f, 0, 0).is_null());
        assert!(rec.last().raw.contains("instanceName is a null pointer"));
        assert!(ffi::instantiate::<M>(name.as_ptr(), 1, null(), null(), &f, 0, 0).is_null());
        assert!(rec.last().raw.contains("fmuGUID is a null pointer"));
        let n = rec.count();
        assert!(
            ffi::instantiate::<M>(name.as_ptr(), 1, g.as_ptr(), null(), null(), 0, 0).is_null()
        );
        assert_eq!(rec.count(), n, "no logger to call");

        // Without a logger function the instance still works.
        let silent = Fmi2CallbackFunctions {
            logger: None,
            ..callbacks(&rec)
        };
        let c = ffi::instantiate::<M>(name.as_ptr(), 1, g.as_ptr(), null(), &silent, 0, 1);
        assert!(!c.is_null());
        assert_eq!(ffi::do_step::<M>(c, 0.0, 1.0, 1), ERROR);
        ffi::free_instance::<M>(c);

        let c = ffi::instantiate::<M>(name.as_ptr(), 1, g.as_ptr(), null(), &f, 0, 0);
        assert!(!c.is_null());
        ffi::free_instance::<M>(c);
    }
}

#[test]
fn a_null_component_is_an_error() {
    let c: Fmi2Component = null_mut();
    let vr: c_uint = 0;
    let mut r = 0.0;
    let mut i: c_int = 0;
    let mut s: Fmi2String = null();
    let mut st: Fmi2FmuState = null_mut();
    let mut size = 0usize;
    let mut buf = [0 as c_char; 8];
    let order: c_int = 1;
    unsafe {
        assert_eq!(ffi::set_debug_logging::<M>(c, 1, 0, null()), ERROR);
        assert_eq!(ffi::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0), ERROR);
        assert_eq!(ffi::enter_initialization_mode::<M>(c), ERROR);
        assert_eq!(ffi::exit_initialization_mode::<M>(c), ERROR);
        assert_eq!(ffi::terminate::<M>(c), ERROR);
        assert_eq!(ffi::reset::<M>(c), ERROR);
        assert_eq!(ffi::get_real::<M>(c, &vr, 1, &mut r), ERROR);
        assert_eq!(ffi::get_integer::<M>(c, &vr, 1, &mut i), ERROR);
        assert_eq!(ffi::get_boolean::<M>(c, &vr, 1, &mut i), ERROR);
        assert_eq!(ffi::get_string::<M>(c, &vr, 1, &mut s), ERROR);
        assert_eq!(ffi::set_real::<M>(c, &vr, 1, &r), ERROR);
        assert_eq!(ffi::set_integer::<M>(c, &vr, 1, &i), ERROR);
        assert_eq!(ffi::set_boolean::<M>(c, &vr, 1, &i), ERROR);
        assert_eq!(ffi::set_string::<M>(c, &vr, 1, &s), ERROR);
        assert_eq!(ffi::get_fmu_state::<M>(c, &mut st), ERROR);
        assert_eq!(ffi::set_fmu_state::<M>(c, st), ERROR);
        assert_eq!(ffi::free_fmu_state::<M>(c, &mut st), ERROR);
        assert_eq!(ffi::serialized_fmu_state_size::<M>(c, st, &mut size), ERROR);
        assert_eq!(
            ffi::serialize_fmu_state::<M>(c, st, buf.as_mut_ptr(), buf.len()),
            ERROR
        );
        assert_eq!(
            ffi::deserialize_fmu_state::<M>(c, buf.as_ptr(), buf.len(), &mut st),
            ERROR
        );
        assert_eq!(ffi::get_directional_derivative::<M>(c), ERROR);
        assert_eq!(
            ffi::set_real_input_derivatives::<M>(c, &vr, 1, &order, &r),
            ERROR
        );
        assert_eq!(
            ffi::get_real_output_derivatives::<M>(c, &vr, 1, &order, &mut r),
            ERROR
        );
        assert_eq!(ffi::do_step::<M>(c, 0.0, 1.0, 0), ERROR);
        assert_eq!(ffi::cancel_step::<M>(c), ERROR);
        assert_eq!(ffi::get_status::<M>(c, 0, &mut i), ERROR);
        assert_eq!(ffi::get_real_status::<M>(c, 2, &mut r), ERROR);
        assert_eq!(ffi::get_integer_status::<M>(c, 0, &mut i), ERROR);
        assert_eq!(ffi::get_boolean_status::<M>(c, 3, &mut i), ERROR);
        assert_eq!(ffi::get_string_status::<M>(c, 1, &mut s), ERROR);
        ffi::free_instance::<M>(c); // ignored
    }
}

/// Run `f`, expect fmi2Error and a logged message containing "null pointer" and `call`; the
/// instance is then in the Error state (FMI 2.0 §2.1.3) and is brought back with
/// fmi2SetFMUstate from `saved`, the recovery the standard offers.
fn expect_null_error(
    rec: &Record,
    c: Fmi2Component,
    saved: Fmi2FmuState,
    call: &str,
    f: impl FnOnce() -> c_int,
) {
    let n = rec.count();
    assert_eq!(f(), ERROR, "{call}");
    assert_eq!(rec.count(), n + 1, "{call}: one message expected");
    let e = rec.last();
    assert_eq!(e.status, ERROR);
    assert!(
        e.raw.contains("null pointer") && e.raw.contains(call),
        "{call}: {}",
        e.raw
    );
    unsafe {
        // In the Error state a step is refused ...
        assert_eq!(
            ffi::do_step::<M>(c, 0.0, 1e-3, 1),
            ERROR,
            "{call}: not in the Error state"
        );
        assert!(
            rec.last().raw.contains("not allowed in state Error"),
            "{}",
            rec.last().raw
        );
        // ... and restoring a state saved before recovers the instance.
        assert_eq!(ffi::set_fmu_state::<M>(c, saved), OK, "{call}: recovery");
    }
}

#[test]
fn null_pointer_arguments_are_errors() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    let mut saved: Fmi2FmuState = null_mut();
    assert_eq!(unsafe { ffi::get_fmu_state::<M>(c, &mut saved) }, OK);
    let vr: c_uint = U;
    let mut r = 1.0;
    let mut i: c_int = 0;
    let mut s: Fmi2String = null();
    let order: c_int = 1;
    let mut size = 0usize;
    unsafe {
        expect_null_error(&rec, c, saved, "fmi2SetDebugLogging", || {
            ffi::set_debug_logging::<M>(c, 1, 1, null())
        });
        let cats: [Fmi2String; 1] = [null()];
        expect_null_error(&rec, c, saved, "fmi2SetDebugLogging", || {
            ffi::set_debug_logging::<M>(c, 1, 1, cats.as_ptr())
        });

        expect_null_error(&rec, c, saved, "fmi2GetReal", || {
            ffi::get_real::<M>(c, null(), 1, &mut r)
        });
        expect_null_error(&rec, c, saved, "fmi2GetReal", || {
            ffi::get_real::<M>(c, &vr, 1, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetInteger", || {
            ffi::get_integer::<M>(c, null(), 1, &mut i)
        });
        expect_null_error(&rec, c, saved, "fmi2GetInteger", || {
            ffi::get_integer::<M>(c, &N, 1, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetBoolean", || {
            ffi::get_boolean::<M>(c, null(), 1, &mut i)
        });
        expect_null_error(&rec, c, saved, "fmi2GetBoolean", || {
            ffi::get_boolean::<M>(c, &FLAG, 1, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetString", || {
            ffi::get_string::<M>(c, null(), 1, &mut s)
        });
        expect_null_error(&rec, c, saved, "fmi2GetString", || {
            ffi::get_string::<M>(c, &LABEL, 1, null_mut())
        });

        expect_null_error(&rec, c, saved, "fmi2SetReal", || {
            ffi::set_real::<M>(c, null(), 1, &r)
        });
        expect_null_error(&rec, c, saved, "fmi2SetReal", || {
            ffi::set_real::<M>(c, &vr, 1, null())
        });
        expect_null_error(&rec, c, saved, "fmi2SetInteger", || {
            ffi::set_integer::<M>(c, null(), 1, &i)
        });
        expect_null_error(&rec, c, saved, "fmi2SetInteger", || {
            ffi::set_integer::<M>(c, &N, 1, null())
        });
        expect_null_error(&rec, c, saved, "fmi2SetBoolean", || {
            ffi::set_boolean::<M>(c, null(), 1, &i)
        });
        expect_null_error(&rec, c, saved, "fmi2SetBoolean", || {
            ffi::set_boolean::<M>(c, &FLAG, 1, null())
        });
        let txt = cstr("t");
        let p: Fmi2String = txt.as_ptr();
        expect_null_error(&rec, c, saved, "fmi2SetString", || {
            ffi::set_string::<M>(c, null(), 1, &p)
        });
        expect_null_error(&rec, c, saved, "fmi2SetString", || {
            ffi::set_string::<M>(c, &LABEL, 1, null())
        });
        let np: Fmi2String = null();
        expect_null_error(&rec, c, saved, "fmi2SetString", || {
            ffi::set_string::<M>(c, &LABEL, 1, &np)
        });

        expect_null_error(&rec, c, saved, "fmi2SetRealInputDerivatives", || {
            ffi::set_real_input_derivatives::<M>(c, null(), 1, &order, &r)
        });
        expect_null_error(&rec, c, saved, "fmi2SetRealInputDerivatives", || {
            ffi::set_real_input_derivatives::<M>(c, &vr, 1, null(), &r)
        });
        expect_null_error(&rec, c, saved, "fmi2SetRealInputDerivatives", || {
            ffi::set_real_input_derivatives::<M>(c, &vr, 1, &order, null())
        });
        let x: c_uint = X;
        expect_null_error(&rec, c, saved, "fmi2GetRealOutputDerivatives", || {
            ffi::get_real_output_derivatives::<M>(c, null(), 1, &order, &mut r)
        });
        expect_null_error(&rec, c, saved, "fmi2GetRealOutputDerivatives", || {
            ffi::get_real_output_derivatives::<M>(c, &x, 1, null(), &mut r)
        });
        expect_null_error(&rec, c, saved, "fmi2GetRealOutputDerivatives", || {
            ffi::get_real_output_derivatives::<M>(c, &x, 1, &order, null_mut())
        });

        // FMU state functions.
        expect_null_error(&rec, c, saved, "fmi2GetFMUstate", || {
            ffi::get_fmu_state::<M>(c, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2SetFMUstate", || {
            ffi::set_fmu_state::<M>(c, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2SerializedFMUstateSize", || {
            ffi::serialized_fmu_state_size::<M>(c, null_mut(), &mut size)
        });
        let mut st: Fmi2FmuState = null_mut();
        assert_eq!(ffi::get_fmu_state::<M>(c, &mut st), OK);
        assert!(!st.is_null());
        expect_null_error(&rec, c, saved, "fmi2SerializedFMUstateSize", || {
            ffi::serialized_fmu_state_size::<M>(c, st, null_mut())
        });
        assert_eq!(ffi::serialized_fmu_state_size::<M>(c, st, &mut size), OK);
        assert!(size > 0);
        let mut buf = vec![0 as c_char; size];
        expect_null_error(&rec, c, saved, "fmi2SerializeFMUstate", || {
            ffi::serialize_fmu_state::<M>(c, null_mut(), buf.as_mut_ptr(), size)
        });
        expect_null_error(&rec, c, saved, "fmi2SerializeFMUstate", || {
            ffi::serialize_fmu_state::<M>(c, st, null_mut(), size)
        });
        assert_eq!(
            ffi::serialize_fmu_state::<M>(c, st, buf.as_mut_ptr(), size),
            OK
        );
        let mut st2: Fmi2FmuState = null_mut();
        expect_null_error(&rec, c, saved, "fmi2DeSerializeFMUstate", || {
            ffi::deserialize_fmu_state::<M>(c, null(), size, &mut st2)
        });
        expect_null_error(&rec, c, saved, "fmi2DeSerializeFMUstate", || {
            ffi::deserialize_fmu_state::<M>(c, buf.as_ptr(), size, null_mut())
        });
        assert!(st2.is_null());

        // Status queries.
        expect_null_error(&rec, c, saved, "fmi2GetStatus", || {
            ffi::get_status::<M>(c, 0, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetRealStatus", || {
            ffi::get_real_status::<M>(c, 2, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetIntegerStatus", || {
            ffi::get_integer_status::<M>(c, 0, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetBooleanStatus", || {
            ffi::get_boolean_status::<M>(c, 3, null_mut())
        });
        expect_null_error(&rec, c, saved, "fmi2GetStringStatus", || {
            ffi::get_string_status::<M>(c, 1, null_mut())
        });

        // fmi2FreeFMUstate with a null FMU state is ignored (FMI 2.0: "If a null pointer is
        // provided, the call is ignored").
        let mut nothing: Fmi2FmuState = null_mut();
        assert_eq!(ffi::free_fmu_state::<M>(c, &mut nothing), OK);
        assert_eq!(ffi::free_fmu_state::<M>(c, null_mut()), OK);
        assert_eq!(ffi::free_fmu_state::<M>(c, &mut st), OK);
        assert!(
            st.is_null(),
            "fmi2FreeFMUstate returns a null pointer in its argument"
        );

        // Zero-length arrays may be null.
        assert_eq!(ffi::get_real::<M>(c, null(), 0, null_mut()), OK);
        assert_eq!(ffi::set_real::<M>(c, null(), 0, null()), OK);

        // The instance is still healthy.
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.5, 1), OK);
        assert_eq!(get_real(c, X), 2.0 * 1.0 * 0.5);
        ffi::free_instance::<M>(c);
    }
}

#[test]
fn a_panic_in_do_step_is_caught_logged_and_poisons_the_instance() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    unsafe {
        assert_eq!(set_real(c, U, PANIC_U), OK);
        let n = rec.count();
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.1, 1), ERROR);
        assert_eq!(rec.count(), n + 1);
        let e = rec.last();
        assert_eq!(e.status, ERROR);
        assert_eq!(e.category.as_deref(), Some("logStatusError"));
        assert!(
            e.raw.contains("panic") && e.raw.contains("magic value 666 panics"),
            "{}",
            e.raw
        );
        // The instance is in the Error state: no more steps, but get and reset work.
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.1, 1), ERROR);
        assert!(
            rec.last()
                .raw
                .contains("fmi2DoStep is not allowed in state Error"),
            "{}",
            rec.last().raw
        );
        assert_eq!(set_real(c, U, 1.0), ERROR);
        assert_eq!(get_real(c, U), PANIC_U);
        assert_eq!(ffi::reset::<M>(c), OK);
        assert_eq!(ffi::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(ffi::enter_initialization_mode::<M>(c), OK);
        assert_eq!(ffi::exit_initialization_mode::<M>(c), OK);
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.1, 1), OK);
        ffi::free_instance::<M>(c);
    }
}

#[test]
fn percent_and_hash_in_messages_are_escaped() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    unsafe {
        let cat = cstr("50%s#r3#");
        let cats = [cat.as_ptr()];
        assert_eq!(ffi::set_debug_logging::<M>(c, 1, 1, cats.as_ptr()), ERROR);
        let e = rec.last();
        assert!(e.raw.contains("'50%%s##r3##'"), "{}", e.raw);
        // printf turns it back into the text with '#' still doubled (FMI's own escape).
        let f = e
            .formatted
            .expect("the message is not a safe printf format string");
        assert!(f.contains("'50%s##r3##'"), "{f}");
        assert!(f.replace("##", "#").contains("'50%s#r3#'"));
        // The refused call left the instance in the Error state: start it again.
        assert_eq!(ffi::reset::<M>(c), OK);
        assert_eq!(ffi::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(ffi::enter_initialization_mode::<M>(c), OK);
        assert_eq!(ffi::exit_initialization_mode::<M>(c), OK);

        // The Discard message of the model carries a '%' as well.
        assert_eq!(set_real(c, U, DISCARD_U), OK);
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.1, 1), DISCARD);
        let e = rec.last();
        assert_eq!(e.status, DISCARD);
        assert_eq!(e.category.as_deref(), Some("logStatusDiscard"));
        assert!(e.raw.contains("555 %% discards"), "{}", e.raw);
        assert!(e.formatted.unwrap().contains("555 % discards"));
        // Every message this instance sent was a safe format string.
        assert!(rec.all().iter().all(|e| e.formatted.is_some()));
        assert!(rec.all().iter().all(|e| e.instance == "c-abi"));
        ffi::free_instance::<M>(c);
    }
}

#[test]
fn status_queries() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    let mut b: c_int = 7;
    let mut t = f64::NAN;
    let mut i: c_int = 0;
    let mut s: Fmi2String = null();
    unsafe {
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.25, 1), OK);
        assert_eq!(ffi::get_boolean_status::<M>(c, 3, &mut b), OK);
        assert_eq!(b, 0);
        assert_eq!(ffi::get_real_status::<M>(c, 2, &mut t), OK);
        assert_eq!(t, 0.25);
        // Kinds that a synchronous FMU does not provide: fmi2Discard, "not able to return the
        // required status information" (FMI 2.0 §2.1.3), and the instance goes on.
        assert_eq!(ffi::get_status::<M>(c, 0, &mut i), DISCARD);
        assert!(rec.last().raw.contains("fmi2DoStepStatus"));
        assert_eq!(ffi::get_string_status::<M>(c, 1, &mut s), DISCARD);
        assert_eq!(ffi::get_integer_status::<M>(c, 0, &mut i), DISCARD);
        assert_eq!(ffi::get_real_status::<M>(c, 3, &mut t), DISCARD);
        assert_eq!(ffi::get_boolean_status::<M>(c, 2, &mut b), DISCARD);
        // Unsupported functions are errors, which leave the instance in the Error state;
        // fmi2SetFMUstate recovers it.
        let mut saved: Fmi2FmuState = null_mut();
        assert_eq!(ffi::get_fmu_state::<M>(c, &mut saved), OK);
        assert_eq!(ffi::cancel_step::<M>(c), ERROR);
        assert_eq!(ffi::get_directional_derivative::<M>(c), ERROR);
        assert!(rec.last().raw.contains("fmi2GetDirectionalDerivative"));
        assert_eq!(ffi::do_step::<M>(c, 0.25, 0.25, 1), ERROR);
        assert_eq!(ffi::set_fmu_state::<M>(c, saved), OK);
        assert_eq!(ffi::free_fmu_state::<M>(c, &mut saved), OK);

        // After a Discard: terminated, last successful time at the step start.
        assert_eq!(set_real(c, U, DISCARD_U), OK);
        assert_eq!(ffi::do_step::<M>(c, 0.25, 0.25, 1), DISCARD);
        assert_eq!(ffi::get_boolean_status::<M>(c, 3, &mut b), OK);
        assert_eq!(b, 1);
        assert_eq!(ffi::get_real_status::<M>(c, 2, &mut t), OK);
        assert_eq!(t, 0.25);
        assert_eq!(ffi::terminate::<M>(c), OK);
        assert_eq!(ffi::get_boolean_status::<M>(c, 3, &mut b), OK);
        // A step after terminate is refused and leaves the instance in the Error state.
        assert_eq!(ffi::do_step::<M>(c, 0.25, 0.25, 1), ERROR);
        assert_eq!(ffi::terminate::<M>(c), ERROR);
        assert!(rec
            .last()
            .raw
            .contains("fmi2Terminate is not allowed in state Error"));
        // Not allowed in Instantiated.
        assert_eq!(ffi::reset::<M>(c), OK);
        assert_eq!(ffi::get_boolean_status::<M>(c, 3, &mut b), ERROR);
        ffi::free_instance::<M>(c);
    }
}

#[test]
fn values_through_the_c_functions() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    unsafe {
        let mut s: [Fmi2String; 1] = [null()];
        assert_eq!(ffi::get_string::<M>(c, &LABEL, 1, s.as_mut_ptr()), OK);
        assert_eq!(CStr::from_ptr(s[0]).to_str().unwrap(), "hello");
        let new = cstr("world");
        let p = [new.as_ptr()];
        assert_eq!(ffi::set_string::<M>(c, &LABEL, 1, p.as_ptr()), OK);
        drop(new);
        // Booleans are 0/1 ints.
        let t: c_int = 5;
        assert_eq!(ffi::set_boolean::<M>(c, &FLAG, 1, &t), OK);
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.5, 1), OK);
        let mut b: c_int = 9;
        assert_eq!(ffi::get_boolean::<M>(c, &FLAG, 1, &mut b), OK);
        assert_eq!(b, 1);
        assert_eq!(ffi::get_string::<M>(c, &LABEL, 1, s.as_mut_ptr()), OK);
        assert_eq!(CStr::from_ptr(s[0]).to_str().unwrap(), "world");
        // Several values, more than the on-stack buffer of the C layer.
        let vrs: Vec<c_uint> = (0..40).map(|k| [Y, X, U, OFFSET][k % 4]).collect();
        let mut out = vec![0.0; vrs.len()];
        assert_eq!(
            ffi::get_real::<M>(c, vrs.as_ptr(), vrs.len(), out.as_mut_ptr()),
            OK
        );
        for (k, v) in out.iter().enumerate() {
            let expect = [0.5 + 2.0, 2.0 * 0.5, 1.0, 0.5][k % 4];
            assert_eq!(*v, expect, "{k}");
        }
        let vals = [2.0; 20];
        let us = [U; 20];
        assert_eq!(
            ffi::set_real::<M>(c, us.as_ptr(), us.len(), vals.as_ptr()),
            OK
        );
        let nan = f64::NAN;
        assert_eq!(ffi::set_real::<M>(c, &U, 1, &nan), ERROR);
        assert!(
            rec.last().raw.contains("'u'") && rec.last().raw.contains("NaN"),
            "{}",
            rec.last().raw
        );
        ffi::free_instance::<M>(c);
    }
}

#[test]
fn fmu_state_through_the_c_functions() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    unsafe {
        let mut st: Fmi2FmuState = null_mut();
        assert_eq!(set_real(c, U, 1.5), OK);
        let (vr, order, d) = (U, 1, 0.75);
        assert_eq!(
            ffi::set_real_input_derivatives::<M>(c, &vr, 1, &order, &d),
            OK
        );
        assert_eq!(ffi::do_step::<M>(c, 0.0, 0.1, 1), OK);
        assert_eq!(ffi::get_fmu_state::<M>(c, &mut st), OK);
        let run = |c: Fmi2Component| -> Vec<u64> {
            let mut out = Vec::new();
            for k in 0..5 {
                let t = 0.1 + 0.1 * k as f64;
                assert_eq!(ffi::do_step::<M>(c, t, 0.1, 1), OK);
                out.push(get_real(c, X).to_bits());
                out.push(get_real(c, Y).to_bits());
            }
            out
        };
        let first = run(c);
        assert_eq!(ffi::set_fmu_state::<M>(c, st), OK);
        assert_eq!(run(c), first);

        // Serialize, free, deserialize into another instance.
        let mut size = 0;
        assert_eq!(ffi::serialized_fmu_state_size::<M>(c, st, &mut size), OK);
        let mut small = vec![0 as c_char; size - 1];
        assert_eq!(
            ffi::serialize_fmu_state::<M>(c, st, small.as_mut_ptr(), small.len()),
            ERROR
        );
        assert!(
            rec.last().raw.contains("smaller than"),
            "{}",
            rec.last().raw
        );
        let mut buf = vec![0 as c_char; size];
        assert_eq!(
            ffi::serialize_fmu_state::<M>(c, st, buf.as_mut_ptr(), size),
            OK
        );
        assert_eq!(ffi::free_fmu_state::<M>(c, &mut st), OK);
        assert!(st.is_null());
        ffi::free_instance::<M>(c);

        let rec2 = Record::default();
        let c2 = instantiate(&rec2);
        let mut st2: Fmi2FmuState = null_mut();
        assert_eq!(
            ffi::deserialize_fmu_state::<M>(c2, buf.as_ptr(), size, &mut st2),
            OK
        );
        assert_eq!(ffi::set_fmu_state::<M>(c2, st2), OK);
        assert_eq!(run(c2), first);
        // Deserializing into an existing FMU state overwrites it.
        assert_eq!(
            ffi::deserialize_fmu_state::<M>(c2, buf.as_ptr(), size, &mut st2),
            OK
        );
        assert_eq!(ffi::set_fmu_state::<M>(c2, st2), OK);
        assert_eq!(run(c2), first);
        // Garbage is refused.
        let junk = [b'x' as c_char; 10];
        let mut st3: Fmi2FmuState = null_mut();
        assert_eq!(
            ffi::deserialize_fmu_state::<M>(c2, junk.as_ptr(), junk.len(), &mut st3),
            ERROR
        );
        assert!(st3.is_null());
        assert_eq!(ffi::free_fmu_state::<M>(c2, &mut st2), OK);
        ffi::free_instance::<M>(c2);
    }
}

/// Another model type: its functions must recognise a component or FMU state of the test model.
#[derive(Clone, Serialize, Deserialize)]
struct Other(TestModel);

impl Model for Other {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "other_model",
        ..TestModel::INFO
    };
    fn new(values: &Values) -> Self {
        Other(TestModel::new(values))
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

#[test]
fn foreign_components_and_states_are_refused() {
    let rec = Record::default();
    let c = stepping_c(&rec);
    let rec_o = Record::default();
    let name = cstr("other");
    let g = cstr(&fmi2_slave::xml::guid(&Other::INFO));
    let f = callbacks(&rec_o);
    unsafe {
        // A test-model component handed to the other model's functions.
        assert_eq!(ffi::do_step::<Other>(c, 0.0, 0.1, 1), ERROR);
        // The test model's GUID is not the other model's.
        let gm = cstr(&guid());
        assert!(
            ffi::instantiate::<Other>(name.as_ptr(), 1, gm.as_ptr(), null(), &f, 0, 0).is_null()
        );
        let o = ffi::instantiate::<Other>(name.as_ptr(), 1, g.as_ptr(), null(), &f, 0, 0);
        assert!(!o.is_null());
        // An FMU state of the test model handed to the other model.
        let mut st: Fmi2FmuState = null_mut();
        assert_eq!(ffi::get_fmu_state::<M>(c, &mut st), OK);
        let n = rec_o.count();
        assert_eq!(ffi::set_fmu_state::<Other>(o, st), ERROR);
        assert_eq!(rec_o.count(), n + 1);
        assert!(
            rec_o.last().raw.contains("not created by this FMU"),
            "{}",
            rec_o.last().raw
        );
        // A serialized state of the test model is refused by the other model.
        let mut size = 0;
        assert_eq!(ffi::serialized_fmu_state_size::<M>(c, st, &mut size), OK);
        let mut buf = vec![0 as c_char; size];
        assert_eq!(
            ffi::serialize_fmu_state::<M>(c, st, buf.as_mut_ptr(), size),
            OK
        );
        let mut st_o: Fmi2FmuState = null_mut();
        assert_eq!(
            ffi::deserialize_fmu_state::<Other>(o, buf.as_ptr(), size, &mut st_o),
            ERROR
        );
        assert!(
            rec_o.last().raw.contains("test_model"),
            "{}",
            rec_o.last().raw
        );
        assert_eq!(ffi::free_fmu_state::<M>(c, &mut st), OK);
        ffi::free_instance::<Other>(o);
        ffi::free_instance::<M>(c);
    }
}

/// The state machine lives in `Instance`: the same sequence of calls, legal and illegal,
/// through the safe `Instance` and through the C ABI returns the same statuses and leaves
/// both in the same state after every call (the Error state after a refusal included).
#[test]
fn the_safe_instance_and_the_c_abi_follow_the_same_state_machine() {
    use fmi2_slave::{Refused, State};
    let rec = Record::default();
    let c = instantiate(&rec);
    let mut safe = new_instance();
    let state_c = |c: Fmi2Component| unsafe {
        // The component behind the pointer (the layout is the layer's own).
        (*(c as *mut ffi::Component<M>)).instance.state()
    };
    let code = |r: fmi2_slave::CallResult| match r {
        Ok(()) => OK,
        Err(Refused::Discard) => DISCARD,
        Err(Refused::Error) => ERROR,
        Err(Refused::Fatal) => 4,
    };
    type Step<'a> = (
        &'a str,
        Box<dyn Fn(&mut Inst) -> c_int>,
        Box<dyn Fn(Fmi2Component) -> c_int>,
    );
    let steps: Vec<Step> = vec![
        (
            "doStep before initialization",
            Box::new(move |i| code(i.do_step(0.0, 1e-3))),
            Box::new(|c| unsafe { ffi::do_step::<M>(c, 0.0, 1e-3, 1) }),
        ),
        (
            "reset from Error",
            Box::new(move |i| code(i.reset())),
            Box::new(|c| unsafe { ffi::reset::<M>(c) }),
        ),
        (
            "setup",
            Box::new(move |i| code(i.setup_experiment(None, 0.0, None))),
            Box::new(|c| unsafe { ffi::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0) }),
        ),
        (
            "enter",
            Box::new(move |i| code(i.enter_initialization_mode())),
            Box::new(|c| unsafe { ffi::enter_initialization_mode::<M>(c) }),
        ),
        (
            "exit",
            Box::new(move |i| code(i.exit_initialization_mode())),
            Box::new(|c| unsafe { ffi::exit_initialization_mode::<M>(c) }),
        ),
        (
            "set a fixed parameter in Step Mode",
            Box::new(move |i| code(i.set_real(&[GAIN], &[1.0]))),
            Box::new(|c| unsafe { set_real(c, GAIN, 1.0) }),
        ),
        (
            "empty set in the Error state",
            Box::new(move |i| code(i.set_real(&[], &[]))),
            Box::new(|c| unsafe { ffi::set_real::<M>(c, null(), 0, null()) }),
        ),
        (
            "get in the Error state",
            Box::new(move |i| {
                let mut o = [0.0];
                code(i.get_real(&[Y], &mut o))
            }),
            Box::new(|c| unsafe {
                let mut o = 0.0;
                ffi::get_real::<M>(c, &Y, 1, &mut o)
            }),
        ),
        (
            "status getter in the Error state",
            Box::new(move |i| {
                code(
                    i.boolean_status(fmi2_slave::StatusKind::Terminated)
                        .map(|_| ()),
                )
            }),
            Box::new(|c| unsafe {
                let mut b = 0;
                ffi::get_boolean_status::<M>(c, 3, &mut b)
            }),
        ),
        (
            "unsupported status kind in the Error state",
            Box::new(move |i| {
                code(
                    i.real_status(fmi2_slave::StatusKind::DoStepStatus)
                        .map(|_| ()),
                )
            }),
            Box::new(|c| unsafe {
                let mut x = 0.0;
                ffi::get_real_status::<M>(c, 0, &mut x)
            }),
        ),
        (
            "doStep in the Error state",
            Box::new(move |i| code(i.do_step(0.0, 1e-3))),
            Box::new(|c| unsafe { ffi::do_step::<M>(c, 0.0, 1e-3, 1) }),
        ),
    ];
    let mut saw_error = false;
    for (what, safe_call, c_call) in &steps {
        let a = safe_call(&mut safe);
        let b = c_call(c);
        assert_eq!(a, b, "{what}: status");
        assert_eq!(safe.state(), state_c(c), "{what}: state");
        saw_error |= safe.state() == State::Error;
    }
    assert!(saw_error);
    assert_eq!(safe.state(), State::Error);
    unsafe { ffi::free_instance::<M>(c) };
}

/// logCalls: off even with loggingOn at instantiation; named in fmi2SetDebugLogging, every call
/// is logged with its arguments (a getter with what it returned) and its status.
#[test]
fn the_call_log_names_every_call_its_arguments_and_its_status() {
    let rec = Record::default();
    let c = stepping_c(&rec); // loggingOn = 1 at instantiation
    let calls = |rec: &Record| -> Vec<String> {
        rec.all()
            .into_iter()
            .filter(|e| e.category.as_deref() == Some("logCalls"))
            .map(|e| e.formatted.unwrap_or(e.raw))
            .collect()
    };
    unsafe {
        assert_eq!(set_real(c, U, 2.0), OK);
        assert!(calls(&rec).is_empty(), "logCalls is off by default");
        let cat = cstr("logCalls");
        let cats = [cat.as_ptr()];
        assert_eq!(ffi::set_debug_logging::<M>(c, 1, 1, cats.as_ptr()), OK);
        assert_eq!(set_real(c, U, 2.5), OK);
        assert_eq!(ffi::do_step::<M>(c, 0.0, 1e-3, 1), OK);
        let mut y = 0.0;
        assert_eq!(ffi::get_real::<M>(c, &Y, 1, &mut y), OK);
        assert_eq!(set_real(c, GAIN, 1.0), ERROR); // fixed parameter in Step Mode
        ffi::free_instance::<M>(c);
    }
    let log = calls(&rec);
    assert!(
        log[0].starts_with(
            "fmi2SetDebugLogging(loggingOn = 1, categories = [\"logCalls\"]) -> fmi2OK"
        ),
        "{log:?}"
    );
    assert_eq!(
        log[1],
        format!("fmi2SetReal(vr = [{U}], value = [2.5]) -> fmi2OK")
    );
    assert!(
        log[2].starts_with(
            "fmi2DoStep(currentCommunicationPoint = 0e0, communicationStepSize = 1e-3"
        ),
        "{}",
        log[2]
    );
    assert_eq!(log[3], format!("fmi2GetReal(vr = [{Y}]) = [5.5] -> fmi2OK"));
    // A refused call's line carries the reason (the message logged with its status).
    assert!(
        log[4].starts_with(&format!(
            "fmi2SetReal(vr = [{GAIN}], value = [1.0]) -> fmi2Error: "
        )) && log[4].contains("gain"),
        "{}",
        log[4]
    );
    assert_eq!(log[5], "fmi2FreeInstance() -> fmi2OK");
}

/// Handles into unmapped memory, freed handles and a component passed as an FMU state are
/// refused with fmi2Error before anything is read through them (the registry of live handles).
#[test]
fn wild_and_stale_handles_are_refused_without_being_read() {
    // An address in the first 64 KiB, which Linux never maps (vm.mmap_min_addr).
    let wild = 0x1000_usize as *mut c_void;
    let vr: c_uint = 0;
    let mut r = 0.0;
    unsafe {
        assert_eq!(ffi::do_step::<M>(wild, 0.0, 0.1, 1), ERROR);
        assert_eq!(ffi::get_real::<M>(wild, &vr, 1, &mut r), ERROR);
        ffi::free_instance::<M>(wild);
        let rec = Record::default();
        let c = stepping_c(&rec);
        let n = rec.count();
        assert_eq!(ffi::set_fmu_state::<M>(c, wild), ERROR);
        assert!(rec.count() > n, "the refusal is logged");
        assert!(
            rec.last().raw.contains("was not created by this FMU"),
            "{:?}",
            rec.last()
        );
        // A component is not an FMU state (both begin with the same magic number).
        let c2 = stepping_c(&rec);
        assert_eq!(ffi::set_fmu_state::<M>(c, c2), ERROR);
        // A freed FMU state and a freed component.
        let mut st: Fmi2FmuState = null_mut();
        let c3 = stepping_c(&rec);
        assert_eq!(ffi::get_fmu_state::<M>(c3, &mut st), OK);
        let stale = st;
        assert_eq!(ffi::free_fmu_state::<M>(c3, &mut st), OK);
        assert_eq!(ffi::set_fmu_state::<M>(c3, stale), ERROR);
        // The component just called (the one this thread's liveness memo holds) is refused
        // once freed.
        assert_eq!(ffi::get_real::<M>(c2, &vr, 1, &mut r), OK);
        ffi::free_instance::<M>(c2);
        assert_eq!(ffi::do_step::<M>(c2, 0.0, 0.1, 1), ERROR);
        assert_eq!(ffi::get_real::<M>(c2, &vr, 1, &mut r), ERROR);
        ffi::free_instance::<M>(c2); // a second free is ignored
        ffi::free_instance::<M>(c3);
        ffi::free_instance::<M>(c);
    }
}
