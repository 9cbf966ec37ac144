//! The FMI 3.0 C ABI of Co-Simulation and Model Exchange, generic over the model: [`crate::export_fmi3!`]
//! instantiates it for one model type. Every entry point checks its pointers, catches panics
//! (none crosses the C boundary: a panic moves the instance to Terminated with the panic's
//! message logged) and answers misuse with fmi3Error and a logged reason.
//!
//! All 75 functions of `headers/fmi3Functions.h` (FMI 3.0.2) are exported ([`EXPORTED`]).
//! Those of Co-Simulation and Model Exchange that the FMUs use work, the FMU-state functions
//! included (their states live in a registry of addresses, as the instances do); the others are
//! refused with fmi3Error and the reason: the types no variable has (Float32, Int8, ...,
//! Binary), configuration (no structural parameters), directional and adjoint derivatives,
//! intervals and shifts (every clock is triggered), fmi3EvaluateDiscreteStates, the variable
//! dependencies, and Scheduled Execution, whose instantiation returns NULL with the reason logged.

use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

use fmi2_slave::{registry, Model, Vr};

use crate::fmu_state::Snapshot;
use crate::instance::{Instance, LogSink};
use crate::state::{Call, CallResult, Refused, Status};

pub type Fmi3Instance = *mut c_void;
pub type Fmi3InstanceEnvironment = *mut c_void;
pub type Fmi3Status = c_int;
pub type Fmi3String = *const c_char;
/// `fmi3Boolean` and `fmi3Clock` are C `bool`s; they are read as bytes (any nonzero byte is
/// true), so that a caller's stray value is not undefined behaviour on this side.
pub type Fmi3Boolean = u8;

/// `fmi3LogMessageCallback`.
pub type Fmi3LogMessage = unsafe extern "C" fn(
    instance_environment: Fmi3InstanceEnvironment,
    status: Fmi3Status,
    category: Fmi3String,
    message: Fmi3String,
);

/// `fmi3IntermediateUpdateCallback` (never called: the FMUs provide no intermediate update).
pub type Fmi3IntermediateUpdate = unsafe extern "C" fn(
    instance_environment: Fmi3InstanceEnvironment,
    intermediate_update_time: f64,
    intermediate_variable_set_requested: Fmi3Boolean,
    intermediate_variable_get_allowed: Fmi3Boolean,
    intermediate_step_finished: Fmi3Boolean,
    can_return_early: Fmi3Boolean,
    early_return_requested: *mut Fmi3Boolean,
    early_return_time: *mut f64,
);

const OK: Fmi3Status = Status::Ok as c_int;
const ERROR: Fmi3Status = Status::Error as c_int;

/// The C functions [`crate::export_fmi3!`] exports, in the order of `fmi3Functions.h`.
pub const EXPORTED: &[&str] = &[
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateModelExchange",
    "fmi3InstantiateCoSimulation",
    "fmi3InstantiateScheduledExecution",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3EnterEventMode",
    "fmi3Terminate",
    "fmi3Reset",
    "fmi3GetFloat32",
    "fmi3GetFloat64",
    "fmi3GetInt8",
    "fmi3GetUInt8",
    "fmi3GetInt16",
    "fmi3GetUInt16",
    "fmi3GetInt32",
    "fmi3GetUInt32",
    "fmi3GetInt64",
    "fmi3GetUInt64",
    "fmi3GetBoolean",
    "fmi3GetString",
    "fmi3GetBinary",
    "fmi3GetClock",
    "fmi3SetFloat32",
    "fmi3SetFloat64",
    "fmi3SetInt8",
    "fmi3SetUInt8",
    "fmi3SetInt16",
    "fmi3SetUInt16",
    "fmi3SetInt32",
    "fmi3SetUInt32",
    "fmi3SetInt64",
    "fmi3SetUInt64",
    "fmi3SetBoolean",
    "fmi3SetString",
    "fmi3SetBinary",
    "fmi3SetClock",
    "fmi3GetNumberOfVariableDependencies",
    "fmi3GetVariableDependencies",
    "fmi3GetFMUState",
    "fmi3SetFMUState",
    "fmi3FreeFMUState",
    "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState",
    "fmi3GetDirectionalDerivative",
    "fmi3GetAdjointDerivative",
    "fmi3EnterConfigurationMode",
    "fmi3ExitConfigurationMode",
    "fmi3GetIntervalDecimal",
    "fmi3GetIntervalFraction",
    "fmi3GetShiftDecimal",
    "fmi3GetShiftFraction",
    "fmi3SetIntervalDecimal",
    "fmi3SetIntervalFraction",
    "fmi3SetShiftDecimal",
    "fmi3SetShiftFraction",
    "fmi3EvaluateDiscreteStates",
    "fmi3UpdateDiscreteStates",
    "fmi3EnterContinuousTimeMode",
    "fmi3CompletedIntegratorStep",
    "fmi3SetTime",
    "fmi3SetContinuousStates",
    "fmi3GetContinuousStateDerivatives",
    "fmi3GetEventIndicators",
    "fmi3GetContinuousStates",
    "fmi3GetNominalsOfContinuousStates",
    "fmi3GetNumberOfEventIndicators",
    "fmi3GetNumberOfContinuousStates",
    "fmi3EnterStepMode",
    "fmi3GetOutputDerivatives",
    "fmi3DoStep",
    "fmi3ActivateModelPartition",
];

/// The logger callback and its environment, copied at instantiation and passed back
/// (`2_3_common_states.adoc:145`).
pub struct CLogger {
    log: Option<Fmi3LogMessage>,
    env: Fmi3InstanceEnvironment,
}

fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

impl LogSink for CLogger {
    fn log(&self, status: Status, category: &str, message: &str) {
        if let Some(log) = self.log {
            // '#' starts a variable reference in a message; a literal one is doubled
            // (2_3_common_states.adoc:126-127).
            let msg = c_string(&message.replace('#', "##"));
            let cat = c_string(category);
            unsafe { log(self.env, status as c_int, cat.as_ptr(), msg.as_ptr()) };
        }
    }
}

/// What an `fmi3Instance` points to. `repr(C)` puts `magic` first for every model type.
#[repr(C)]
pub struct Component<M: Model> {
    magic: u64,
    pub instance: Instance<M, CLogger>,
    /// Keeps the strings returned by fmi3GetString alive until the next call.
    strings: Vec<CString>,
}

/// A tag per model type (FNV-1a of the model identifier), so that a pointer from another FMU
/// of this layer is recognised.
fn magic<M: Model>() -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ 3;
    for b in M::INFO.model_identifier.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The live instances and FMU states of this library are kept by address in the FMI 2.0
/// layer's registry (`fmi2_slave::registry`): a pointer is dereferenced only if this library
/// made it and has not freed it.
unsafe fn component<'a, M: Model>(c: Fmi3Instance) -> Option<&'a mut Component<M>> {
    if c.is_null() || !registry::is_live_component(c) {
        return None;
    }
    let comp = &mut *(c as *mut Component<M>);
    (comp.magic == magic::<M>()).then_some(comp)
}

/// The message of a caught panic.
fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_default()
}

/// Run `f` on the instance with panics caught: the frame of every entry point but
/// instantiation and fmi3FreeInstance. A NULL or unknown instance is fmi3Error (there is no
/// logger to tell).
fn with<M: Model>(
    c: Fmi3Instance,
    call: &str,
    f: impl FnOnce(&mut Component<M>) -> CallResult,
) -> Fmi3Status {
    let Some(comp) = (unsafe { component::<M>(c) }) else {
        return ERROR;
    };
    let comp_ptr: *mut Component<M> = comp;
    match catch_unwind(AssertUnwindSafe(|| f(unsafe { &mut *comp_ptr }))) {
        Ok(Ok(())) => OK,
        Ok(Err(refused)) => refused.status() as c_int,
        Err(panic) => {
            let what = panic_message(&*panic);
            let comp = unsafe { &mut *comp_ptr };
            let _ = catch_unwind(AssertUnwindSafe(|| {
                comp.instance
                    .error(format!("{call}: internal error (panic): {what}"))
            }));
            ERROR
        }
    }
}

/// Borrow a C array of `n` items (none read for n = 0): fmi3Error if the pointer is NULL or
/// `n` items cannot exist in the address space.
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

fn check_array<T, M: Model>(
    comp: &mut Component<M>,
    call: &str,
    what: &str,
    null: bool,
    n: usize,
) -> CallResult {
    if null {
        return Err(comp
            .instance
            .error(format!("{call}: {what} is a NULL pointer (n = {n})")));
    }
    if n > isize::MAX as usize / std::mem::size_of::<T>().max(1) {
        return Err(comp.instance.error(format!(
            "{call}: {what} of n = {n} items cannot exist (more bytes than the address space)"
        )));
    }
    Ok(())
}

unsafe fn str_arg(p: Fmi3String) -> Option<String> {
    (!p.is_null()).then(|| CStr::from_ptr(p).to_string_lossy().into_owned())
}

pub fn get_version() -> *const c_char {
    c"3.0".as_ptr()
}

/// Log the reason of a failed instantiation (if `logging_on`) and return NULL.
fn refuse_instantiation<M: Model>(sink: &CLogger, logging_on: bool, why: &str) -> Fmi3Instance {
    if logging_on {
        let id = M::INFO.model_identifier;
        sink.log(Status::Error, "logStatusError", &format!("[{id}] {why}"));
    }
    std::ptr::null_mut()
}

/// fmi3InstantiateCoSimulation.
///
/// # Safety
/// String arguments are NULL or valid C strings; `required` is NULL or holds `n_required`
/// value references.
#[allow(clippy::too_many_arguments)]
pub unsafe fn instantiate_co_simulation<M: Model>(
    instance_name: Fmi3String,
    instantiation_token: Fmi3String,
    _resource_path: Fmi3String,
    _visible: Fmi3Boolean,
    logging_on: Fmi3Boolean,
    event_mode_used: Fmi3Boolean,
    _early_return_allowed: Fmi3Boolean,
    _required: *const u32,
    n_required: usize,
    instance_environment: Fmi3InstanceEnvironment,
    log_message: Option<Fmi3LogMessage>,
    _intermediate_update: Option<Fmi3IntermediateUpdate>,
) -> Fmi3Instance {
    const CALL: &str = "fmi3InstantiateCoSimulation";
    let required = (n_required > 0).then(|| {
        format!(
            "{CALL}: nRequiredIntermediateVariables = {n_required}, but this FMU has no variable with \
             intermediateUpdate = true (2_3_common_states.adoc:97-100)"
        )
    });
    instantiate::<M>(
        CALL,
        (instance_name, instantiation_token, logging_on),
        CLogger {
            log: log_message,
            env: instance_environment,
        },
        required,
        |name, token, sink, logging_on| {
            Instance::<M, CLogger>::new(name, token, sink, logging_on, event_mode_used != 0)
        },
    )
}

/// fmi3InstantiateModelExchange, for a model that offers Model Exchange
/// ([`fmi2_slave::Model::MODEL_EXCHANGE`]; NULL with the reason otherwise).
///
/// # Safety
/// String arguments are NULL or valid C strings.
pub unsafe fn instantiate_model_exchange<M: Model>(
    instance_name: Fmi3String,
    instantiation_token: Fmi3String,
    _resource_path: Fmi3String,
    _visible: Fmi3Boolean,
    logging_on: Fmi3Boolean,
    instance_environment: Fmi3InstanceEnvironment,
    log_message: Option<Fmi3LogMessage>,
) -> Fmi3Instance {
    const CALL: &str = "fmi3InstantiateModelExchange";
    instantiate::<M>(
        CALL,
        (instance_name, instantiation_token, logging_on),
        CLogger {
            log: log_message,
            env: instance_environment,
        },
        None,
        Instance::<M, CLogger>::new_model_exchange,
    )
}

/// The frame of both instantiation functions, panics caught: the instance name and the
/// instantiation token checked, then the `refused` reason if there is one, then `make` (which
/// logs its own reason when it refuses); NULL on every refusal.
///
/// # Safety
/// The strings are NULL or valid C strings.
unsafe fn instantiate<M: Model>(
    call: &str,
    (instance_name, instantiation_token, logging_on): (Fmi3String, Fmi3String, Fmi3Boolean),
    sink: CLogger,
    refused: Option<String>,
    make: impl FnOnce(&str, &str, CLogger, bool) -> Result<Instance<M, CLogger>, (CLogger, String)>,
) -> Fmi3Instance {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let logging_on = logging_on != 0;
        let Some(name) = str_arg(instance_name) else {
            return refuse_instantiation::<M>(
                &sink,
                logging_on,
                &format!("{call}: instanceName is a NULL pointer"),
            );
        };
        let Some(token) = str_arg(instantiation_token) else {
            return refuse_instantiation::<M>(
                &sink,
                logging_on,
                &format!(
                    "{call}: instantiationToken is a NULL pointer (2_3_common_states.adoc:66)"
                ),
            );
        };
        if let Some(why) = refused {
            return refuse_instantiation::<M>(&sink, logging_on, &why);
        }
        match make(&name, &token, sink, logging_on) {
            Ok(instance) => {
                let p = Box::into_raw(Box::new(Component::<M> {
                    magic: magic::<M>(),
                    instance,
                    strings: Vec::new(),
                })) as Fmi3Instance;
                registry::register_component(p)
            }
            // The instance has logged the reason.
            Err(_) => std::ptr::null_mut(),
        }
    }));
    result.unwrap_or(std::ptr::null_mut())
}

/// fmi3InstantiateScheduledExecution: not offered by this layer, NULL with the reason.
pub fn instantiate_other<M: Model>(
    call: &str,
    interface: &str,
    logging_on: Fmi3Boolean,
    instance_environment: Fmi3InstanceEnvironment,
    log_message: Option<Fmi3LogMessage>,
) -> Fmi3Instance {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let sink = CLogger {
            log: log_message,
            env: instance_environment,
        };
        refuse_instantiation::<M>(
            &sink,
            logging_on != 0,
            &format!(
                "{call}: this FMU offers FMI 3.0 Co-Simulation and Model Exchange, not {interface}"
            ),
        )
    }));
    result.unwrap_or(std::ptr::null_mut())
}

/// fmi3FreeInstance: NULL is ignored (`2_3:195`), an unknown pointer too.
///
/// # Safety
/// `c` is NULL or an instance of this library.
pub unsafe fn free_instance<M: Model>(c: Fmi3Instance) {
    if component::<M>(c).is_none() || !registry::unregister_component(c) {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        let mut comp = Box::from_raw(c as *mut Component<M>);
        comp.magic = 0;
        drop(comp);
    }));
}

/// # Safety
/// `c` is NULL or a live instance; `categories` is NULL or holds `n` C strings.
pub unsafe fn set_debug_logging<M: Model>(
    c: Fmi3Instance,
    on: Fmi3Boolean,
    n: usize,
    categories: *const Fmi3String,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetDebugLogging";
    with::<M>(c, CALL, |comp| {
        let cats = slice(comp, CALL, "categories", categories, n)?;
        let mut names = Vec::with_capacity(n);
        for (k, &p) in cats.iter().enumerate() {
            match str_arg(p) {
                Some(s) => names.push(s),
                None => {
                    return Err(comp
                        .instance
                        .error(format!("{CALL}: categories[{k}] is a NULL pointer")))
                }
            }
        }
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        comp.instance.set_debug_logging(on != 0, &names)
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn enter_initialization_mode<M: Model>(
    c: Fmi3Instance,
    tolerance_defined: Fmi3Boolean,
    tolerance: f64,
    start_time: f64,
    stop_time_defined: Fmi3Boolean,
    stop_time: f64,
) -> Fmi3Status {
    with::<M>(c, "fmi3EnterInitializationMode", |comp| {
        comp.instance.enter_initialization_mode(
            (tolerance_defined != 0).then_some(tolerance),
            start_time,
            (stop_time_defined != 0).then_some(stop_time),
        )
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn exit_initialization_mode<M: Model>(c: Fmi3Instance) -> Fmi3Status {
    with::<M>(c, "fmi3ExitInitializationMode", |comp| {
        comp.instance.exit_initialization_mode()
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn enter_event_mode<M: Model>(c: Fmi3Instance) -> Fmi3Status {
    with::<M>(c, "fmi3EnterEventMode", |comp| {
        comp.instance.enter_event_mode()
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn terminate<M: Model>(c: Fmi3Instance) -> Fmi3Status {
    with::<M>(c, "fmi3Terminate", |comp| comp.instance.terminate())
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn reset<M: Model>(c: Fmi3Instance) -> Fmi3Status {
    with::<M>(c, "fmi3Reset", |comp| comp.instance.reset())
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn get_float64<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *mut f64,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3GetFloat64";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let out = slice_mut(comp, CALL, "values", values, n_values)?;
        comp.instance.get_float64(vrs, out)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn get_int32<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *mut i32,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3GetInt32";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let out = slice_mut(comp, CALL, "values", values, n_values)?;
        comp.instance.get_int32(vrs, out)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn get_boolean<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *mut Fmi3Boolean,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3GetBoolean";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let out = slice_mut(comp, CALL, "values", values, n_values)?;
        let mut b = vec![false; out.len()];
        comp.instance.get_boolean(vrs, &mut b)?;
        for (o, x) in out.iter_mut().zip(b) {
            *o = x as u8;
        }
        Ok(())
    })
}

/// The strings stay valid until the next call on this instance.
///
/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn get_string<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *mut Fmi3String,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3GetString";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let out = slice_mut(comp, CALL, "values", values, n_values)?;
        if vrs.len() != out.len() {
            return Err(comp.instance.error(format!(
                "{CALL}: {} value references but {} values (every variable of this FMU is a scalar)",
                vrs.len(),
                out.len()
            )));
        }
        let strings = comp.instance.get_string(vrs)?;
        comp.strings = strings.iter().map(|s| c_string(s)).collect();
        for (o, s) in out.iter_mut().zip(&comp.strings) {
            *o = s.as_ptr();
        }
        Ok(())
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn get_clock<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *mut Fmi3Boolean,
) -> Fmi3Status {
    const CALL: &str = "fmi3GetClock";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let out = slice_mut(comp, CALL, "values", values, n_vrs)?;
        let mut b = vec![false; out.len()];
        comp.instance.get_clock(vrs, &mut b)?;
        for (o, x) in out.iter_mut().zip(b) {
            *o = x as u8;
        }
        Ok(())
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn set_float64<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *const f64,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetFloat64";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let vals = slice(comp, CALL, "values", values, n_values)?;
        comp.instance.set_float64(vrs, vals)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn set_int32<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *const i32,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetInt32";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let vals = slice(comp, CALL, "values", values, n_values)?;
        comp.instance.set_int32(vrs, vals)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn set_boolean<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *const Fmi3Boolean,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetBoolean";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let vals = slice(comp, CALL, "values", values, n_values)?;
        let b: Vec<bool> = vals.iter().map(|&x| x != 0).collect();
        comp.instance.set_boolean(vrs, &b)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts, the strings are NULL or C
/// strings.
pub unsafe fn set_string<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *const Fmi3String,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetString";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let vals = slice(comp, CALL, "values", values, n_values)?;
        let mut strings = Vec::with_capacity(vals.len());
        for (k, &p) in vals.iter().enumerate() {
            match str_arg(p) {
                Some(s) => strings.push(s),
                None => {
                    return Err(comp
                        .instance
                        .error(format!("{CALL}: values[{k}] is a NULL pointer")))
                }
            }
        }
        comp.instance.set_string(vrs, &strings)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn set_clock<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    values: *const Fmi3Boolean,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetClock";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let vals = slice(comp, CALL, "values", values, n_vrs)?;
        let b: Vec<bool> = vals.iter().map(|&x| x != 0).collect();
        comp.instance.set_clock(vrs, &b)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the output pointers are NULL or writable.
pub unsafe fn update_discrete_states<M: Model>(
    c: Fmi3Instance,
    discrete_states_need_update: *mut Fmi3Boolean,
    terminate_simulation: *mut Fmi3Boolean,
    nominals_changed: *mut Fmi3Boolean,
    values_changed: *mut Fmi3Boolean,
    next_event_time_defined: *mut Fmi3Boolean,
    next_event_time: *mut f64,
) -> Fmi3Status {
    const CALL: &str = "fmi3UpdateDiscreteStates";
    with::<M>(c, CALL, |comp| {
        for (p, what) in [
            (discrete_states_need_update, "discreteStatesNeedUpdate"),
            (terminate_simulation, "terminateSimulation"),
            (nominals_changed, "nominalsOfContinuousStatesChanged"),
            (values_changed, "valuesOfContinuousStatesChanged"),
            (next_event_time_defined, "nextEventTimeDefined"),
        ] {
            if p.is_null() {
                return Err(comp
                    .instance
                    .error(format!("{CALL}: {what} is a NULL pointer")));
            }
        }
        if next_event_time.is_null() {
            return Err(comp
                .instance
                .error(format!("{CALL}: nextEventTime is a NULL pointer")));
        }
        let d = comp.instance.update_discrete_states()?;
        discrete_states_need_update.write(d.discrete_states_need_update as u8);
        terminate_simulation.write(d.terminate_simulation as u8);
        nominals_changed.write(d.nominals_of_continuous_states_changed as u8);
        values_changed.write(d.values_of_continuous_states_changed as u8);
        next_event_time_defined.write(d.next_event_time.is_some() as u8);
        next_event_time.write(d.next_event_time.unwrap_or(0.0));
        Ok(())
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn enter_step_mode<M: Model>(c: Fmi3Instance) -> Fmi3Status {
    with::<M>(c, "fmi3EnterStepMode", |comp| {
        comp.instance.enter_step_mode()
    })
}

/// # Safety
/// `c` is NULL or a live instance; the arrays hold their counts.
pub unsafe fn get_output_derivatives<M: Model>(
    c: Fmi3Instance,
    vrs: *const Vr,
    n_vrs: usize,
    orders: *const i32,
    values: *mut f64,
    n_values: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3GetOutputDerivatives";
    with::<M>(c, CALL, |comp| {
        let vrs = slice(comp, CALL, "valueReferences", vrs, n_vrs)?;
        let orders = slice(comp, CALL, "orders", orders, n_vrs)?;
        let out = slice_mut(comp, CALL, "values", values, n_values)?;
        comp.instance.get_output_derivatives(vrs, orders, out)
    })
}

/// # Safety
/// `c` is NULL or a live instance; the output pointers are NULL or writable.
#[allow(clippy::too_many_arguments)]
pub unsafe fn do_step<M: Model>(
    c: Fmi3Instance,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior_to_current_point: Fmi3Boolean,
    event_handling_needed: *mut Fmi3Boolean,
    terminate_simulation: *mut Fmi3Boolean,
    early_return: *mut Fmi3Boolean,
    last_successful_time: *mut f64,
) -> Fmi3Status {
    const CALL: &str = "fmi3DoStep";
    with::<M>(c, CALL, |comp| {
        for (p, what) in [
            (event_handling_needed, "eventHandlingNeeded"),
            (terminate_simulation, "terminateSimulation"),
            (early_return, "earlyReturn"),
        ] {
            if p.is_null() {
                return Err(comp
                    .instance
                    .error(format!("{CALL}: {what} is a NULL pointer")));
            }
        }
        if last_successful_time.is_null() {
            return Err(comp
                .instance
                .error(format!("{CALL}: lastSuccessfulTime is a NULL pointer")));
        }
        let r = comp
            .instance
            .do_step(current_communication_point, communication_step_size)?;
        event_handling_needed.write(r.event_handling_needed as u8);
        terminate_simulation.write(r.terminate_simulation as u8);
        early_return.write(r.early_return as u8);
        last_successful_time.write(r.last_successful_time);
        Ok(())
    })
}

/// A function this FMU does not offer, or not in Co-Simulation: fmi3Error with the reason
/// (after the state check, for a function some state allows).
pub fn refuse<M: Model>(c: Fmi3Instance, call: Call, name: &str, why: &str) -> Fmi3Status {
    with::<M>(c, name, |comp| {
        Err(comp.instance.unsupported(call, name, why))
    })
}

/// A getter or setter of a type no variable of this FMU has (Float32, Int8, ..., Binary):
/// fmi3Error naming what the first value reference is (nothing to do for none).
///
/// # Safety
/// `c` is NULL or a live instance; `vrs` holds `n_vrs` value references.
pub unsafe fn wrong_type<M: Model>(
    c: Fmi3Instance,
    name: &str,
    type_name: &str,
    vrs: *const Vr,
    n_vrs: usize,
) -> Fmi3Status {
    with::<M>(c, name, |comp| {
        let vrs = slice(comp, name, "valueReferences", vrs, n_vrs)?;
        comp.instance.refuse_type(name, type_name, vrs)
    })
}

/// The interval and shift functions ([`Instance::clock_timing`]).
///
/// # Safety
/// `c` is NULL or a live instance; `vrs` holds `n_vrs` value references.
pub unsafe fn clock_timing<M: Model>(
    c: Fmi3Instance,
    call: Call,
    name: &str,
    vrs: *const Vr,
    n_vrs: usize,
) -> Fmi3Status {
    with::<M>(c, name, |comp| {
        let vrs = slice(comp, name, "valueReferences", vrs, n_vrs)?;
        comp.instance.clock_timing(call, name, vrs)
    })
}

/// What an `fmi3FMUState` points to. `repr(C)` puts `magic` first for every model type.
#[repr(C)]
struct StateBox<M: Model> {
    magic: u64,
    snapshot: Snapshot<M>,
}

/// A tag per model type for FMU states, other than the instances' ([`magic`]), so that an
/// instance pointer passed as a state (or the reverse) is recognised.
fn state_magic<M: Model>() -> u64 {
    magic::<M>() ^ 0x5354_4154_4533_0000
}

unsafe fn state_box<'a, M: Model>(
    comp: &mut Component<M>,
    call: &str,
    s: *mut c_void,
) -> Result<&'a mut StateBox<M>, Refused> {
    if s.is_null() {
        return Err(comp
            .instance
            .error(format!("{call}: FMUState is a NULL pointer")));
    }
    if registry::is_live_state(s) {
        let b = &mut *(s as *mut StateBox<M>);
        if b.magic == state_magic::<M>() {
            return Ok(b);
        }
    }
    Err(comp.instance.error(format!(
        "{call}: {s:p} is not an FMU state of this FMU (not made by it, or freed)"
    )))
}

/// Store `snapshot` in `*state`: a new state if `*state` is NULL, else the state given
/// (overwritten: "a previously returned FMUState that is no longer needed and can be
/// overwritten", `2_2_common_mechanisms.adoc:451`).
unsafe fn put_state<M: Model>(
    comp: &mut Component<M>,
    call: &str,
    state: *mut *mut c_void,
    snapshot: Snapshot<M>,
) -> CallResult {
    if (*state).is_null() {
        let p = Box::into_raw(Box::new(StateBox {
            magic: state_magic::<M>(),
            snapshot,
        })) as *mut c_void;
        *state = registry::register_state(p);
    } else {
        state_box(comp, call, *state)?.snapshot = snapshot;
    }
    Ok(())
}

/// fmi3GetFMUState: a new state in `*state` if it is NULL, else the given state overwritten.
///
/// # Safety
/// `c` is NULL or a live instance; `state` is NULL or points to a readable and writable pointer.
pub unsafe fn get_fmu_state<M: Model>(c: Fmi3Instance, state: *mut *mut c_void) -> Fmi3Status {
    const NAME: &str = "fmi3GetFMUState";
    with::<M>(c, NAME, |comp| {
        if state.is_null() {
            comp.instance.check_named(Call::FmuState, NAME)?;
            return Err(comp
                .instance
                .error(format!("{NAME}: FMUState is a NULL pointer")));
        }
        if !(*state).is_null() {
            // A state given to be overwritten must be ours before anything is computed.
            comp.instance.check_named(Call::FmuState, NAME)?;
            state_box(comp, NAME, *state)?;
        }
        let snapshot = comp.instance.snapshot()?;
        put_state(comp, NAME, state, snapshot)
    })
}

/// fmi3SetFMUState.
///
/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn set_fmu_state<M: Model>(c: Fmi3Instance, state: *mut c_void) -> Fmi3Status {
    const NAME: &str = "fmi3SetFMUState";
    with::<M>(c, NAME, |comp| {
        comp.instance.check_named(Call::FmuState, NAME)?;
        let b = state_box(comp, NAME, state)?;
        comp.instance.restore(&b.snapshot)
    })
}

/// fmi3FreeFMUState: NULL (or a pointer to NULL) is ignored; `*state` is NULL afterwards.
///
/// # Safety
/// `c` is NULL or a live instance; `state` is NULL or readable and writable.
pub unsafe fn free_fmu_state<M: Model>(c: Fmi3Instance, state: *mut *mut c_void) -> Fmi3Status {
    const NAME: &str = "fmi3FreeFMUState";
    with::<M>(c, NAME, |comp| {
        comp.instance.check_named(Call::FmuState, NAME)?;
        if state.is_null() || (*state).is_null() {
            return Ok(());
        }
        state_box(comp, NAME, *state)?;
        // Only the call that takes it out of the registry frees it: two threads freeing one
        // state at once both pass the check above.
        if !registry::unregister_state(*state) {
            return Err(comp.instance.error(format!(
                "{NAME}: {:p} is being freed by another call",
                *state
            )));
        }
        let mut b = Box::from_raw(*state as *mut StateBox<M>);
        b.magic = 0;
        drop(b);
        *state = std::ptr::null_mut();
        Ok(())
    })
}

/// fmi3SerializedFMUStateSize.
///
/// # Safety
/// `c` is NULL or a live instance; `size` is NULL or writable.
pub unsafe fn serialized_fmu_state_size<M: Model>(
    c: Fmi3Instance,
    state: *mut c_void,
    size: *mut usize,
) -> Fmi3Status {
    const NAME: &str = "fmi3SerializedFMUStateSize";
    with::<M>(c, NAME, |comp| {
        comp.instance.check_named(Call::FmuState, NAME)?;
        let b = state_box(comp, NAME, state)?;
        if size.is_null() {
            return Err(comp
                .instance
                .error(format!("{NAME}: size is a NULL pointer")));
        }
        *size = comp.instance.serialize_snapshot(NAME, &b.snapshot)?.len();
        Ok(())
    })
}

/// fmi3SerializeFMUState into `bytes` of `size` bytes (at least the size reported).
///
/// # Safety
/// `c` is NULL or a live instance; `bytes` holds `size` writable bytes.
pub unsafe fn serialize_fmu_state<M: Model>(
    c: Fmi3Instance,
    state: *mut c_void,
    bytes: *mut u8,
    size: usize,
) -> Fmi3Status {
    const NAME: &str = "fmi3SerializeFMUState";
    with::<M>(c, NAME, |comp| {
        comp.instance.check_named(Call::FmuState, NAME)?;
        let b = state_box(comp, NAME, state)?;
        let data = comp.instance.serialize_snapshot(NAME, &b.snapshot)?;
        if data.len() > size {
            return Err(comp.instance.error(format!(
                "{NAME}: a buffer of {size} bytes is smaller than the {} bytes of the state                  (fmi3SerializedFMUStateSize)",
                data.len()
            )));
        }
        let out = slice_mut(comp, NAME, "serializedState", bytes, data.len())?;
        out.copy_from_slice(&data);
        Ok(())
    })
}

/// fmi3DeserializeFMUState: the bytes checked ([`Instance::deserialize_snapshot`]), then a
/// new state in `*state` if it is NULL, else the given state overwritten.
///
/// # Safety
/// `c` is NULL or a live instance; `bytes` holds `size` readable bytes; `state` is NULL or
/// readable and writable.
pub unsafe fn deserialize_fmu_state<M: Model>(
    c: Fmi3Instance,
    bytes: *const u8,
    size: usize,
    state: *mut *mut c_void,
) -> Fmi3Status {
    const NAME: &str = "fmi3DeserializeFMUState";
    with::<M>(c, NAME, |comp| {
        comp.instance.check_named(Call::FmuState, NAME)?;
        if state.is_null() {
            return Err(comp
                .instance
                .error(format!("{NAME}: FMUState is a NULL pointer")));
        }
        if !(*state).is_null() {
            state_box(comp, NAME, *state)?;
        }
        let data = slice(comp, NAME, "serializedState", bytes, size)?;
        let snapshot = comp.instance.deserialize_snapshot(data)?;
        put_state(comp, NAME, state, snapshot)
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn enter_continuous_time_mode<M: Model>(c: Fmi3Instance) -> Fmi3Status {
    with::<M>(c, "fmi3EnterContinuousTimeMode", |comp| {
        comp.instance.enter_continuous_time_mode()
    })
}

/// # Safety
/// `c` is NULL or a live instance; the output pointers are NULL or writable.
pub unsafe fn completed_integrator_step<M: Model>(
    c: Fmi3Instance,
    _no_set_fmu_state_prior_to_current_point: Fmi3Boolean,
    enter_event_mode: *mut Fmi3Boolean,
    terminate_simulation: *mut Fmi3Boolean,
) -> Fmi3Status {
    const CALL: &str = "fmi3CompletedIntegratorStep";
    with::<M>(c, CALL, |comp| {
        for (p, what) in [
            (enter_event_mode, "enterEventMode"),
            (terminate_simulation, "terminateSimulation"),
        ] {
            if p.is_null() {
                comp.instance.check(Call::CompletedIntegratorStep)?;
                return Err(comp
                    .instance
                    .error(format!("{CALL}: {what} is a NULL pointer")));
            }
        }
        let (enter, terminate) = comp.instance.completed_integrator_step()?;
        enter_event_mode.write(enter as u8);
        terminate_simulation.write(terminate as u8);
        Ok(())
    })
}

/// # Safety
/// `c` is NULL or a live instance.
pub unsafe fn set_time<M: Model>(c: Fmi3Instance, time: f64) -> Fmi3Status {
    with::<M>(c, "fmi3SetTime", |comp| comp.instance.set_time(time))
}

/// # Safety
/// `c` is NULL or a live instance; `x` holds `n` values.
pub unsafe fn set_continuous_states<M: Model>(
    c: Fmi3Instance,
    x: *const f64,
    n: usize,
) -> Fmi3Status {
    const CALL: &str = "fmi3SetContinuousStates";
    with::<M>(c, CALL, |comp| {
        comp.instance.check(Call::SetContinuousStates)?;
        let x = slice(comp, CALL, "continuousStates", x, n)?;
        comp.instance.set_continuous_states(x)
    })
}

/// The four getters of a vector of Model Exchange (states, derivatives, event indicators,
/// nominals): the state check first, then the array, then the instance's call.
unsafe fn me_vector<M: Model>(
    c: Fmi3Instance,
    call: Call,
    what: &str,
    out: *mut f64,
    n: usize,
    f: impl FnOnce(&mut Instance<M, CLogger>, &mut [f64]) -> CallResult,
) -> Fmi3Status {
    let name = call.name();
    with::<M>(c, name, |comp| {
        comp.instance.check(call)?;
        let out = slice_mut(comp, name, what, out, n)?;
        f(&mut comp.instance, out)
    })
}

/// # Safety
/// `c` is NULL or a live instance; `x` holds `n` writable values.
pub unsafe fn get_continuous_states<M: Model>(
    c: Fmi3Instance,
    x: *mut f64,
    n: usize,
) -> Fmi3Status {
    me_vector::<M>(
        c,
        Call::GetContinuousStates,
        "continuousStates",
        x,
        n,
        |i, o| i.get_continuous_states(o),
    )
}

/// # Safety
/// `c` is NULL or a live instance; `dx` holds `n` writable values.
pub unsafe fn get_continuous_state_derivatives<M: Model>(
    c: Fmi3Instance,
    dx: *mut f64,
    n: usize,
) -> Fmi3Status {
    me_vector::<M>(
        c,
        Call::GetContinuousStateDerivatives,
        "derivatives",
        dx,
        n,
        |i, o| i.get_continuous_state_derivatives(o),
    )
}

/// # Safety
/// `c` is NULL or a live instance; `z` holds `n` writable values.
pub unsafe fn get_event_indicators<M: Model>(c: Fmi3Instance, z: *mut f64, n: usize) -> Fmi3Status {
    me_vector::<M>(
        c,
        Call::GetEventIndicators,
        "eventIndicators",
        z,
        n,
        |i, o| i.get_event_indicators(o),
    )
}

/// # Safety
/// `c` is NULL or a live instance; `nominals` holds `n` writable values.
pub unsafe fn get_nominals_of_continuous_states<M: Model>(
    c: Fmi3Instance,
    nominals: *mut f64,
    n: usize,
) -> Fmi3Status {
    me_vector::<M>(
        c,
        Call::GetNominalsOfContinuousStates,
        "nominals",
        nominals,
        n,
        |i, o| i.get_nominals_of_continuous_states(o),
    )
}

/// fmi3GetNumberOfContinuousStates and fmi3GetNumberOfEventIndicators.
///
/// # Safety
/// `c` is NULL or a live instance; `n` is NULL or writable.
pub unsafe fn get_number_of<M: Model>(c: Fmi3Instance, call: Call, n: *mut usize) -> Fmi3Status {
    let name = call.name();
    with::<M>(c, name, |comp| {
        comp.instance.check(call)?;
        if n.is_null() {
            let what = match call {
                Call::GetNumberOfContinuousStates => "nContinuousStates",
                _ => "nEventIndicators",
            };
            return Err(comp
                .instance
                .error(format!("{name}: {what} is a NULL pointer")));
        }
        let count = match call {
            Call::GetNumberOfContinuousStates => comp.instance.number_of_continuous_states()?,
            _ => comp.instance.number_of_event_indicators()?,
        };
        n.write(count);
        Ok(())
    })
}
