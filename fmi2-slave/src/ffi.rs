//! The FMI 2.0 C ABI (Co-Simulation, and Model Exchange at the end of the file), generic over
//! the model. [`export_fmi2!`] instantiates it
//! for one model type in the FMU's cdylib. Every entry point checks its pointers, catches
//! panics (none crosses the C boundary) and answers misuse with fmi2Error and a logged reason.
//!
//! One concern, the 34 functions of fmi2Functions.h side by side with their argument checks and
//! call-log descriptions, kept in one file on purpose (about 900 lines): reading one function
//! next to the others is how a reviewer checks that they treat pointers and lengths alike.

use crate::registry;
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::instance::{Instance, LogSink, Snapshot};
use crate::model::Model;
use crate::state::{Call, Refused, Status, StatusKind};
use crate::variables::Vr;

pub type Fmi2Status = c_int;
pub type Fmi2Component = *mut c_void;
pub type Fmi2FmuState = *mut c_void;
pub type Fmi2String = *const c_char;
pub type Fmi2Boolean = c_int;

const ERROR: Fmi2Status = Status::Error as c_int;

/// `fmi2CallbackLogger`: a printf-style variadic function.
pub type Fmi2Logger = unsafe extern "C" fn(
    env: *mut c_void,
    instance_name: Fmi2String,
    status: c_int,
    category: Fmi2String,
    message: Fmi2String,
    ...
);

/// `fmi2CallbackFunctions`, as passed to fmi2Instantiate.
#[repr(C)]
pub struct Fmi2CallbackFunctions {
    pub logger: Option<Fmi2Logger>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    pub component_environment: *mut c_void,
}

/// The logger callback and its environment, copied at fmi2Instantiate.
pub struct CLogger {
    logger: Option<Fmi2Logger>,
    env: *mut c_void,
    instance_name: CString,
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

impl LogSink for CLogger {
    fn log(&self, status: Status, category: &str, message: &str) {
        if let Some(logger) = self.logger {
            // The message is a printf format string and '#' starts a variable reference: escape both.
            let msg = c_string(&message.replace('%', "%%").replace('#', "##"));
            let cat = c_string(category);
            unsafe {
                logger(
                    self.env,
                    self.instance_name.as_ptr(),
                    status as c_int,
                    cat.as_ptr(),
                    msg.as_ptr(),
                )
            };
        }
    }

    fn log_or_stderr(&self, status: Status, category: &str, message: &str) {
        if self.logger.is_some() {
            self.log(status, category, message);
        } else {
            eprintln!(
                "{} ({}): {message}",
                self.instance_name.to_string_lossy(),
                crate::state::status_name(status)
            );
        }
    }
}

/// What an `fmi2Component` points to. `repr(C)` puts `magic` first for every model type, so
/// that a pointer from another FMU of this layer is recognised by reading the same field.
#[repr(C)]
pub struct Component<M: Model> {
    magic: u64,
    pub instance: Instance<M, CLogger>,
    /// Keeps the strings returned by fmi2GetString alive until the next call.
    strings: Vec<CString>,
    string_ptrs: Vec<Fmi2String>,
}

#[repr(C)]
struct StateBox<M> {
    magic: u64,
    snapshot: Snapshot<M>,
}

/// A tag per model type, so that a pointer from another FMU or a freed one is recognised.
fn magic<M: Model>() -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in M::INFO.model_identifier.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

unsafe fn component<'a, M: Model>(c: Fmi2Component) -> Option<&'a mut Component<M>> {
    if c.is_null() || !registry::is_live_component(c) {
        return None;
    }
    let comp = &mut *(c as *mut Component<M>);
    (comp.magic == magic::<M>()).then_some(comp)
}

/// Run `f` on the component with panics caught: the common frame of every entry point. The
/// instance has already applied the state machine's consequence of a refusal; a panic poisons
/// it. With the call log on, `describe` (evaluated after the call, so that it can show what a
/// getter returned) names the call and its arguments.
fn with<M: Model>(
    c: Fmi2Component,
    describe: impl FnOnce() -> String,
    f: impl FnOnce(&mut Component<M>) -> Result<(), Refused>,
) -> Fmi2Status {
    let Some(comp) = (unsafe { component::<M>(c) }) else {
        return ERROR;
    };
    let comp_ptr: *mut Component<M> = comp;
    let status = match catch_unwind(AssertUnwindSafe(|| f(unsafe { &mut *comp_ptr }))) {
        Ok(Ok(())) => Status::Ok,
        Ok(Err(refused)) => refused.status(),
        Err(panic) => {
            let comp = unsafe { &mut *comp_ptr };
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            let _ = catch_unwind(AssertUnwindSafe(|| comp.instance.poison(&what)));
            Status::Error
        }
    };
    let comp = unsafe { &mut *comp_ptr };
    if comp.instance.logs_call(status) {
        let _ = catch_unwind(AssertUnwindSafe(|| {
            comp.instance.log_call(&describe(), status)
        }));
    }
    status as c_int
}

/// Up to 8 items of a C array, for the call log (`null` for a null pointer).
///
/// # Safety
/// `p` is null or points to `n` readable items (what the call itself reads).
unsafe fn items<T: std::fmt::Debug>(p: *const T, n: usize) -> String {
    if p.is_null() {
        return if n == 0 { "[]".into() } else { "null".into() };
    }
    let shown = n.min(8);
    let mut s = format!("{:?}", std::slice::from_raw_parts(p, shown));
    if n > shown {
        s.pop();
        s.push_str(&format!(", ... ({n} items)]"));
    }
    s
}

/// Check a C array argument of `n` items: `Err` (logged) if the pointer is null or `n` items
/// cannot exist in the address space.
fn check_array<T, M: Model>(
    comp: &mut Component<M>,
    call: &str,
    what: &str,
    null: bool,
    n: usize,
) -> Result<(), Refused> {
    if null {
        return Err(comp
            .instance
            .error(format!("{call}: {what} is a null pointer (n = {n})")));
    }
    if n > isize::MAX as usize / std::mem::size_of::<T>().max(1) {
        return Err(comp.instance.error(format!(
            "{call}: {what} of n = {n} items cannot exist (more bytes than the address space)"
        )));
    }
    Ok(())
}

/// Borrow a C array of `n` items.
unsafe fn slice<'a, T, M: Model>(
    comp: &mut Component<M>,
    call: &str,
    what: &str,
    p: *const T,
    n: usize,
) -> Result<&'a [T], Refused> {
    if n == 0 {
        return Ok(&[]);
    }
    check_array::<T, M>(comp, call, what, p.is_null(), n)?;
    Ok(std::slice::from_raw_parts(p, n))
}

unsafe fn slice_mut<'a, T, M: Model>(
    comp: &mut Component<M>,
    call: &str,
    what: &str,
    p: *mut T,
    n: usize,
) -> Result<&'a mut [T], Refused> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_array::<T, M>(comp, call, what, p.is_null(), n)?;
    Ok(std::slice::from_raw_parts_mut(p, n))
}

unsafe fn str_arg(p: Fmi2String) -> Option<String> {
    (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned())
}

pub fn get_types_platform() -> *const c_char {
    c"default".as_ptr()
}

pub fn get_version() -> *const c_char {
    c"2.0".as_ptr()
}

/// fmi2Instantiate.
///
/// # Safety
/// Pointer arguments must be null or valid C strings / a valid callback struct.
pub unsafe fn instantiate<M: Model>(
    instance_name: Fmi2String,
    fmu_type: c_int,
    guid: Fmi2String,
    _resource_location: Fmi2String,
    functions: *const Fmi2CallbackFunctions,
    _visible: Fmi2Boolean,
    logging_on: Fmi2Boolean,
) -> Fmi2Component {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let (logger, env) = if functions.is_null() {
            (None, std::ptr::null_mut())
        } else {
            ((*functions).logger, (*functions).component_environment)
        };
        let name = str_arg(instance_name);
        let sink = CLogger {
            logger,
            env,
            instance_name: c_string(name.as_deref().unwrap_or("?")),
        };
        let id = M::INFO.model_identifier;
        let fail = |sink: CLogger, msg: String| {
            sink.log(Status::Error, "logStatusError", &format!("[{id}] {msg}"));
            std::ptr::null_mut()
        };
        if functions.is_null() {
            return std::ptr::null_mut();
        }
        let Some(name) = name else {
            return fail(
                sink,
                "fmi2Instantiate: instanceName is a null pointer".into(),
            );
        };
        let interface = match fmu_type {
            0 => crate::state::Interface::ModelExchange,
            1 => crate::state::Interface::CoSimulation,
            _ => {
                let supported = if M::MODEL_EXCHANGE.is_some() {
                    "fmi2ModelExchange (0) and fmi2CoSimulation (1)"
                } else {
                    "only fmi2CoSimulation (1)"
                };
                return fail(sink, format!("fmi2Instantiate: fmuType {fmu_type} requested, this FMU supports {supported}"));
            }
        };
        let Some(guid) = str_arg(guid) else {
            return fail(sink, "fmi2Instantiate: fmuGUID is a null pointer".into());
        };
        match Instance::<M, CLogger>::new_for(interface, &name, &guid, sink, logging_on != 0) {
            Ok(mut instance) if instance.logs_call(Status::Ok) => {
                instance.log_call(
                    &format!(
                        "fmi2Instantiate(instanceName = {name:?}, fmuType = {fmu_type}, fmuGUID = {guid:?}, \
                         fmuResourceLocation = {:?}, visible = {_visible}, loggingOn = {logging_on})",
                        str_arg(_resource_location)
                    ),
                    Status::Ok,
                );
                registry::register_component(Box::into_raw(Box::new(Component::<M> {
                    magic: magic::<M>(),
                    instance,
                    strings: Vec::new(),
                    string_ptrs: Vec::new(),
                })) as Fmi2Component)
            }
            Ok(instance) => registry::register_component(Box::into_raw(Box::new(Component::<M> {
                magic: magic::<M>(),
                instance,
                strings: Vec::new(),
                string_ptrs: Vec::new(),
            })) as Fmi2Component),
            Err((sink, msg)) => fail(sink, msg),
        }
    }));
    result.unwrap_or(std::ptr::null_mut())
}

/// # Safety
/// `c` must be null or a component of this model that has not been freed.
pub unsafe fn free_instance<M: Model>(c: Fmi2Component) {
    if let Some(comp) = component::<M>(c) {
        if comp.instance.logs_call(Status::Ok) {
            let _ = catch_unwind(AssertUnwindSafe(|| {
                comp.instance.log_call("fmi2FreeInstance()", Status::Ok)
            }));
        }
        if !registry::unregister_component(c) {
            return;
        }
        let _ = catch_unwind(AssertUnwindSafe(|| {
            let mut comp = Box::from_raw(c as *mut Component<M>);
            comp.magic = 0;
            drop(comp);
        }));
    }
}

/// # Safety
/// As for every entry point: `c` is null or a live component; arrays hold `n` items.
pub unsafe fn set_debug_logging<M: Model>(
    c: Fmi2Component,
    on: Fmi2Boolean,
    n: usize,
    categories: *const Fmi2String,
) -> Fmi2Status {
    let describe = || {
        let names: Vec<String> = (0..n.min(8))
            .map(|k| {
                if categories.is_null() {
                    "null".into()
                } else {
                    str_arg(*categories.add(k)).unwrap_or_else(|| "null".into())
                }
            })
            .collect();
        format!("fmi2SetDebugLogging(loggingOn = {on}, categories = {names:?})")
    };
    with::<M>(c, describe, |comp| {
        let cats = slice(comp, "fmi2SetDebugLogging", "categories", categories, n)?;
        let mut names = Vec::with_capacity(n);
        for &p in cats {
            match str_arg(p) {
                Some(s) => names.push(s),
                None => {
                    return Err(comp
                        .instance
                        .error("fmi2SetDebugLogging: a category is a null pointer"))
                }
            }
        }
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        comp.instance.set_debug_logging(on != 0, &refs)
    })
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn setup_experiment<M: Model>(
    c: Fmi2Component,
    tolerance_defined: Fmi2Boolean,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: Fmi2Boolean,
    stop_time: f64,
) -> Fmi2Status {
    let describe = || {
        format!(
            "fmi2SetupExperiment(toleranceDefined = {tolerance_defined}, tolerance = {tolerance:e}, startTime = {start_time:e}, stopTimeDefined = {stop_time_defined}, stopTime = {stop_time:e})"
        )
    };
    with::<M>(c, describe, |comp| {
        comp.instance.setup_experiment(
            (tolerance_defined != 0).then_some(tolerance),
            start_time,
            (stop_time_defined != 0).then_some(stop_time),
        )
    })
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn enter_initialization_mode<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2EnterInitializationMode()".into(),
        |comp| comp.instance.enter_initialization_mode(),
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn exit_initialization_mode<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2ExitInitializationMode()".into(),
        |comp| comp.instance.exit_initialization_mode(),
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn terminate<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2Terminate()".into(),
        |comp| comp.instance.terminate(),
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn reset<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(c, || "fmi2Reset()".into(), |comp| comp.instance.reset())
}

macro_rules! get_set {
    ($get:ident, $set:ident, $cty:ty, $getname:literal, $setname:literal) => {
        /// # Safety
        /// See [`set_debug_logging`]. The caller's arrays are used in place: nothing is copied
        /// or allocated in proportion to `n`.
        pub unsafe fn $get<M: Model>(
            c: Fmi2Component,
            vr: *const c_uint,
            n: usize,
            value: *mut $cty,
        ) -> Fmi2Status {
            let describe = || {
                format!(
                    "{}(vr = {}) = {}",
                    $getname,
                    items(vr, n),
                    items(value as *const $cty, n)
                )
            };
            with::<M>(c, describe, |comp| {
                let vrs = slice(comp, $getname, "vr", vr, n)?;
                let out = slice_mut(comp, $getname, "value", value, n)?;
                comp.instance.$get(vrs, out)
            })
        }

        /// # Safety
        /// See [`set_debug_logging`] and the getter.
        pub unsafe fn $set<M: Model>(
            c: Fmi2Component,
            vr: *const c_uint,
            n: usize,
            value: *const $cty,
        ) -> Fmi2Status {
            let describe = || {
                format!(
                    "{}(vr = {}, value = {})",
                    $setname,
                    items(vr, n),
                    items(value, n)
                )
            };
            with::<M>(c, describe, |comp| {
                let vrs = slice(comp, $setname, "vr", vr, n)?;
                let vals = slice(comp, $setname, "value", value, n)?;
                comp.instance.$set(vrs, vals)
            })
        }
    };
}

get_set!(get_real, set_real, f64, "fmi2GetReal", "fmi2SetReal");
get_set!(
    get_integer,
    set_integer,
    c_int,
    "fmi2GetInteger",
    "fmi2SetInteger"
);
get_set!(
    get_boolean,
    set_boolean,
    Fmi2Boolean,
    "fmi2GetBoolean",
    "fmi2SetBoolean"
);

/// # Safety
/// See [`set_debug_logging`]. The returned strings stay valid until the next call on `c`.
pub unsafe fn get_string<M: Model>(
    c: Fmi2Component,
    vr: *const c_uint,
    n: usize,
    value: *mut Fmi2String,
) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2GetString(vr = {})", items(vr, n)),
        |comp| {
            let vrs = slice(comp, "fmi2GetString", "vr", vr, n)?;
            let out = slice_mut(comp, "fmi2GetString", "value", value, n)?;
            let strings = comp.instance.get_string(vrs)?;
            comp.strings = strings.iter().map(|s| c_string(s)).collect();
            comp.string_ptrs = comp.strings.iter().map(|s| s.as_ptr()).collect();
            out.copy_from_slice(&comp.string_ptrs);
            Ok(())
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn set_string<M: Model>(
    c: Fmi2Component,
    vr: *const c_uint,
    n: usize,
    value: *const Fmi2String,
) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2SetString(vr = {}, n = {n})", items(vr, n)),
        |comp| {
            let vrs = slice(comp, "fmi2SetString", "vr", vr, n)?;
            let vals = slice(comp, "fmi2SetString", "value", value, n)?;
            let mut owned = Vec::with_capacity(n);
            for &p in vals {
                match str_arg(p) {
                    Some(s) => owned.push(s),
                    None => {
                        return Err(comp
                            .instance
                            .error("fmi2SetString: a value is a null pointer"))
                    }
                }
            }
            comp.instance.set_string(vrs, &owned)
        },
    )
}

unsafe fn state_box<'a, M: Model>(
    comp: &mut Component<M>,
    call: &str,
    s: Fmi2FmuState,
) -> Result<&'a mut StateBox<M>, Refused> {
    if s.is_null() {
        return Err(comp
            .instance
            .error(format!("{call}: FMUstate is a null pointer")));
    }
    if !registry::is_live_state(s) {
        return Err(comp.instance.error(format!(
            "{call}: FMUstate was not created by this FMU (or was freed)"
        )));
    }
    let b = &mut *(s as *mut StateBox<M>);
    if b.magic != magic::<M>() {
        return Err(comp.instance.error(format!(
            "{call}: FMUstate was not created by this FMU (or was freed)"
        )));
    }
    Ok(b)
}

/// # Safety
/// `state` points to null or to an FMU state of this model.
pub unsafe fn get_fmu_state<M: Model>(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2GetFMUstate(FMUstate = {state:?})"),
        |comp| {
            if state.is_null() {
                return Err(comp
                    .instance
                    .error("fmi2GetFMUstate: FMUstate is a null pointer"));
            }
            let snapshot = comp.instance.snapshot()?;
            if (*state).is_null() {
                *state = registry::register_state(Box::into_raw(Box::new(StateBox {
                    magic: magic::<M>(),
                    snapshot,
                })) as Fmi2FmuState);
            } else {
                state_box(comp, "fmi2GetFMUstate", *state)?.snapshot = snapshot;
            }
            Ok(())
        },
    )
}

/// # Safety
/// `state` is an FMU state of this model.
pub unsafe fn set_fmu_state<M: Model>(c: Fmi2Component, state: Fmi2FmuState) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2SetFMUstate(FMUstate = {state:?})"),
        |comp| {
            let b = state_box(comp, "fmi2SetFMUstate", state)?;
            comp.instance.restore(&b.snapshot)
        },
    )
}

/// # Safety
/// `state` points to null or to an FMU state of this model.
pub unsafe fn free_fmu_state<M: Model>(c: Fmi2Component, state: *mut Fmi2FmuState) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2FreeFMUstate(FMUstate = {state:?})"),
        |comp| {
            comp.instance
                .check_named(Call::FmuState, "fmi2FreeFMUstate")?;
            if state.is_null() || (*state).is_null() {
                return Ok(());
            }
            state_box(comp, "fmi2FreeFMUstate", *state)?;
            // Only the call that takes it out of the registry frees it: two threads freeing
            // one state at once both pass the check above.
            if !registry::unregister_state(*state) {
                return Err(comp.instance.error(format!(
                    "fmi2FreeFMUstate: {:p} is being freed by another call",
                    *state
                )));
            }
            let mut b = Box::from_raw(*state as *mut StateBox<M>);
            b.magic = 0;
            drop(b);
            *state = std::ptr::null_mut();
            Ok(())
        },
    )
}

/// # Safety
/// See [`set_fmu_state`]; `size` is writable.
pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: Fmi2Component,
    state: Fmi2FmuState,
    size: *mut usize,
) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2SerializedFMUstateSize(FMUstate = {state:?})"),
        |comp| {
            comp.instance
                .check_named(Call::FmuState, "fmi2SerializedFMUstateSize")?;
            let b = state_box(comp, "fmi2SerializedFMUstateSize", state)?;
            if size.is_null() {
                return Err(comp
                    .instance
                    .error("fmi2SerializedFMUstateSize: size is a null pointer"));
            }
            *size = comp.instance.serialize_snapshot(&b.snapshot)?.len();
            Ok(())
        },
    )
}

/// # Safety
/// See [`set_fmu_state`]; `bytes` holds `size` writable bytes.
pub unsafe fn serialize_fmu_state<M: Model>(
    c: Fmi2Component,
    state: Fmi2FmuState,
    bytes: *mut c_char,
    size: usize,
) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2SerializeFMUstate(FMUstate = {state:?}, size = {size})"),
        |comp| {
            comp.instance
                .check_named(Call::FmuState, "fmi2SerializeFMUstate")?;
            let b = state_box(comp, "fmi2SerializeFMUstate", state)?;
            let data = comp.instance.serialize_snapshot(&b.snapshot)?;
            if data.len() > size {
                return Err(comp.instance.error(format!(
                "fmi2SerializeFMUstate: buffer of {size} bytes is smaller than the {} bytes needed",
                data.len()
            )));
            }
            let out = slice_mut(
                comp,
                "fmi2SerializeFMUstate",
                "serializedState",
                bytes as *mut u8,
                data.len(),
            )?;
            out.copy_from_slice(&data);
            Ok(())
        },
    )
}

/// # Safety
/// `bytes` holds `size` readable bytes; `state` is writable.
pub unsafe fn deserialize_fmu_state<M: Model>(
    c: Fmi2Component,
    bytes: *const c_char,
    size: usize,
    state: *mut Fmi2FmuState,
) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2DeSerializeFMUstate(size = {size})"),
        |comp| {
            if state.is_null() {
                return Err(comp
                    .instance
                    .error("fmi2DeSerializeFMUstate: FMUstate is a null pointer"));
            }
            let data = slice(
                comp,
                "fmi2DeSerializeFMUstate",
                "serializedState",
                bytes as *const u8,
                size,
            )?;
            let snapshot = comp.instance.deserialize_snapshot(data)?;
            if (*state).is_null() {
                *state = registry::register_state(Box::into_raw(Box::new(StateBox {
                    magic: magic::<M>(),
                    snapshot,
                })) as Fmi2FmuState);
            } else {
                state_box(comp, "fmi2DeSerializeFMUstate", *state)?.snapshot = snapshot;
            }
            Ok(())
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn get_directional_derivative<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2GetDirectionalDerivative()".into(),
        |comp| {
            Err(comp.instance.unsupported(
                Call::GetDirectionalDerivative,
                "not provided (providesDirectionalDerivative=\"false\")",
            ))
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn set_real_input_derivatives<M: Model>(
    c: Fmi2Component,
    vr: *const c_uint,
    n: usize,
    order: *const c_int,
    value: *const f64,
) -> Fmi2Status {
    const CALL: &str = "fmi2SetRealInputDerivatives";
    with::<M>(
        c,
        || {
            format!(
                "{CALL}(vr = {}, order = {}, value = {})",
                items(vr, n),
                items(order, n),
                items(value, n)
            )
        },
        |comp| {
            let vrs: &[Vr] = slice(comp, CALL, "vr", vr, n)?;
            let orders = slice(comp, CALL, "order", order, n)?;
            let vals = slice(comp, CALL, "value", value, n)?;
            comp.instance.set_real_input_derivatives(vrs, orders, vals)
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn get_real_output_derivatives<M: Model>(
    c: Fmi2Component,
    vr: *const c_uint,
    n: usize,
    order: *const c_int,
    value: *mut f64,
) -> Fmi2Status {
    const CALL: &str = "fmi2GetRealOutputDerivatives";
    with::<M>(
        c,
        || {
            format!(
                "{CALL}(vr = {}, order = {}) = {}",
                items(vr, n),
                items(order, n),
                items(value as *const f64, n)
            )
        },
        |comp| {
            let vrs: &[Vr] = slice(comp, CALL, "vr", vr, n)?;
            let orders = slice(comp, CALL, "order", order, n)?;
            let out = slice_mut(comp, CALL, "value", value, n)?;
            comp.instance.get_real_output_derivatives(vrs, orders, out)
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn do_step<M: Model>(
    c: Fmi2Component,
    tc: f64,
    h: f64,
    _no_set_prior: Fmi2Boolean,
) -> Fmi2Status {
    with::<M>(
        c,
        || {
            format!("fmi2DoStep(currentCommunicationPoint = {tc:e}, communicationStepSize = {h:e}, noSetFMUStatePriorToCurrentPoint = {_no_set_prior})")
        },
        |comp| comp.instance.do_step(tc, h),
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn cancel_step<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2CancelStep()".into(),
        |comp| {
            Err(comp
                .instance
                .unsupported(Call::CancelStep, "fmi2DoStep is synchronous"))
        },
    )
}

/// The frame of the status getters: the pointer check, then the instance's answer.
unsafe fn status_query<M: Model, T>(
    c: Fmi2Component,
    call: &'static str,
    kind: c_int,
    value: *mut T,
    answer: impl FnOnce(&mut Instance<M, CLogger>) -> Result<T, Refused>,
) -> Fmi2Status {
    with::<M>(
        c,
        || format!("{call}(kind = {kind})"),
        |comp| {
            if value.is_null() {
                comp.instance.check_named(Call::GetStatus, call)?;
                return Err(comp
                    .instance
                    .error(format!("{call}: value is a null pointer")));
            }
            *value = answer(&mut comp.instance)?;
            Ok(())
        },
    )
}

/// # Safety
/// `value` is writable.
pub unsafe fn get_status<M: Model>(c: Fmi2Component, kind: c_int, value: *mut c_int) -> Fmi2Status {
    status_query::<M, c_int>(c, "fmi2GetStatus", kind, value, |i| {
        i.status("fmi2GetStatus", StatusKind::from_code(kind))
            .map(|s| s as c_int)
    })
}

/// # Safety
/// `value` is writable.
pub unsafe fn get_real_status<M: Model>(
    c: Fmi2Component,
    kind: c_int,
    value: *mut f64,
) -> Fmi2Status {
    status_query::<M, f64>(c, "fmi2GetRealStatus", kind, value, |i| {
        i.real_status(StatusKind::from_code(kind))
    })
}

/// # Safety
/// `value` is writable.
pub unsafe fn get_integer_status<M: Model>(
    c: Fmi2Component,
    kind: c_int,
    value: *mut c_int,
) -> Fmi2Status {
    status_query::<M, c_int>(c, "fmi2GetIntegerStatus", kind, value, |i| {
        i.integer_status(StatusKind::from_code(kind))
    })
}

/// # Safety
/// `value` is writable.
pub unsafe fn get_boolean_status<M: Model>(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2Boolean,
) -> Fmi2Status {
    status_query::<M, c_int>(c, "fmi2GetBooleanStatus", kind, value, |i| {
        i.boolean_status(StatusKind::from_code(kind))
            .map(|b| b as c_int)
    })
}

/// # Safety
/// `value` is writable.
pub unsafe fn get_string_status<M: Model>(
    c: Fmi2Component,
    kind: c_int,
    value: *mut Fmi2String,
) -> Fmi2Status {
    status_query::<M, Fmi2String>(c, "fmi2GetStringStatus", kind, value, |i| {
        i.string_status(StatusKind::from_code(kind))
            .map(|()| std::ptr::null())
    })
}

// ---- Model Exchange (FMI 2.0.5 §3.2) ------------------------------------------------------

/// `fmi2EventInfo`, filled by fmi2NewDiscreteStates.
#[repr(C)]
pub struct Fmi2EventInfo {
    pub new_discrete_states_needed: Fmi2Boolean,
    pub terminate_simulation: Fmi2Boolean,
    pub nominals_of_continuous_states_changed: Fmi2Boolean,
    pub values_of_continuous_states_changed: Fmi2Boolean,
    pub next_event_time_defined: Fmi2Boolean,
    pub next_event_time: f64,
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn enter_event_mode<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2EnterEventMode()".into(),
        |comp| comp.instance.enter_event_mode(),
    )
}

/// # Safety
/// See [`set_debug_logging`]; `info` is writable.
pub unsafe fn new_discrete_states<M: Model>(
    c: Fmi2Component,
    info: *mut Fmi2EventInfo,
) -> Fmi2Status {
    const CALL: &str = "fmi2NewDiscreteStates";
    with::<M>(
        c,
        || {
            if info.is_null() {
                format!("{CALL}(eventInfo = null)")
            } else {
                let i = &*info;
                format!(
                    "{CALL}() = {{newDiscreteStatesNeeded = {}, terminateSimulation = {}, \
                     nominalsOfContinuousStatesChanged = {}, valuesOfContinuousStatesChanged = {}, \
                     nextEventTimeDefined = {}, nextEventTime = {:e}}}",
                    i.new_discrete_states_needed,
                    i.terminate_simulation,
                    i.nominals_of_continuous_states_changed,
                    i.values_of_continuous_states_changed,
                    i.next_event_time_defined,
                    i.next_event_time
                )
            }
        },
        |comp| {
            if info.is_null() {
                comp.instance.check(Call::NewDiscreteStates)?;
                return Err(comp
                    .instance
                    .error(format!("{CALL}: eventInfo is a null pointer")));
            }
            let e = comp.instance.new_discrete_states()?;
            *info = Fmi2EventInfo {
                new_discrete_states_needed: e.new_discrete_states_needed as Fmi2Boolean,
                terminate_simulation: e.terminate_simulation as Fmi2Boolean,
                nominals_of_continuous_states_changed: e.nominals_of_continuous_states_changed
                    as Fmi2Boolean,
                values_of_continuous_states_changed: e.values_of_continuous_states_changed
                    as Fmi2Boolean,
                next_event_time_defined: e.next_event_time.is_some() as Fmi2Boolean,
                next_event_time: e.next_event_time.unwrap_or(0.0),
            };
            Ok(())
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn enter_continuous_time_mode<M: Model>(c: Fmi2Component) -> Fmi2Status {
    with::<M>(
        c,
        || "fmi2EnterContinuousTimeMode()".into(),
        |comp| comp.instance.enter_continuous_time_mode(),
    )
}

/// # Safety
/// See [`set_debug_logging`]; the two flags are writable.
pub unsafe fn completed_integrator_step<M: Model>(
    c: Fmi2Component,
    no_set_prior: Fmi2Boolean,
    enter_event_mode: *mut Fmi2Boolean,
    terminate_simulation: *mut Fmi2Boolean,
) -> Fmi2Status {
    const CALL: &str = "fmi2CompletedIntegratorStep";
    with::<M>(
        c,
        || format!("{CALL}(noSetFMUStatePriorToCurrentPoint = {no_set_prior})"),
        |comp| {
            if enter_event_mode.is_null() || terminate_simulation.is_null() {
                comp.instance.check(Call::CompletedIntegratorStep)?;
                return Err(comp.instance.error(format!(
                    "{CALL}: enterEventMode or terminateSimulation is a null pointer"
                )));
            }
            let (enter, terminate) = comp.instance.completed_integrator_step()?;
            *enter_event_mode = enter as Fmi2Boolean;
            *terminate_simulation = terminate as Fmi2Boolean;
            Ok(())
        },
    )
}

/// # Safety
/// See [`set_debug_logging`].
pub unsafe fn set_time<M: Model>(c: Fmi2Component, time: f64) -> Fmi2Status {
    with::<M>(
        c,
        || format!("fmi2SetTime(time = {time:e})"),
        |comp| comp.instance.set_time(time),
    )
}

/// # Safety
/// See [`set_debug_logging`]; `x` holds `nx` readable values.
pub unsafe fn set_continuous_states<M: Model>(
    c: Fmi2Component,
    x: *const f64,
    nx: usize,
) -> Fmi2Status {
    const CALL: &str = "fmi2SetContinuousStates";
    with::<M>(
        c,
        || format!("{CALL}(x = {})", items(x, nx)),
        |comp| {
            comp.instance.check(Call::SetContinuousStates)?;
            let x = slice(comp, CALL, "x", x, nx)?;
            comp.instance.set_continuous_states(x)
        },
    )
}

macro_rules! me_getter {
    ($name:ident, $call:literal, $variant:ident, $what:literal, $method:ident) => {
        /// # Safety
        /// See [`set_debug_logging`]; the array holds `n` writable values.
        pub unsafe fn $name<M: Model>(c: Fmi2Component, out: *mut f64, n: usize) -> Fmi2Status {
            with::<M>(
                c,
                || format!("{}(n = {n}) = {}", $call, items(out as *const f64, n)),
                |comp| {
                    comp.instance.check(Call::$variant)?;
                    let out = slice_mut(comp, $call, $what, out, n)?;
                    comp.instance.$method(out)
                },
            )
        }
    };
}

me_getter!(
    get_derivatives,
    "fmi2GetDerivatives",
    GetDerivatives,
    "derivatives",
    get_derivatives
);
me_getter!(
    get_event_indicators,
    "fmi2GetEventIndicators",
    GetEventIndicators,
    "eventIndicators",
    get_event_indicators
);
me_getter!(
    get_continuous_states,
    "fmi2GetContinuousStates",
    GetContinuousStates,
    "x",
    get_continuous_states
);
me_getter!(
    get_nominals_of_continuous_states,
    "fmi2GetNominalsOfContinuousStates",
    GetNominalsOfContinuousStates,
    "x_nominal",
    get_nominals_of_continuous_states
);
