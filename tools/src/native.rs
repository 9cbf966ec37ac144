//! The native master: the same Gauss–Seidel loop as the fmpy master (`tools/master.py`), in
//! Rust, through the FMUs' C ABI.
//!
//! The FMUs are imported (extracted and their modelDescription parsed) by the `fmi` crate 0.8,
//! and their binaries loaded by it: `fmi::import::from_path` and
//! `fmi::traits::FmiImport::binding`. The crate's own `Instance` has no
//! fmi2SetRealInputDerivatives / fmi2GetRealOutputDerivatives, so the instances are driven
//! here through the raw `Fmi2Binding` in a small safe wrapper ([`FmuLib`], [`Instance`]):
//! every status above fmi2Warning becomes an [`FmuError`] naming the FMU instance, the call, the
//! variables and the last messages the FMU logged. Instances are `!Send`: create each on the
//! thread that uses it.
//!
//! The loop ([`Cosim`]) makes the same calls in the same order as `master.py` with the same
//! time values (`t = k_total * h`), so on the same scenario the two masters' results are
//! bit-identical; the output files have the same columns and the same float formatting
//! (Python's `repr`, see [`py_repr`]).

use std::cell::RefCell;
use std::collections::{BTreeSet, HashMap, VecDeque};
use std::ffi::{c_void, CString};
use std::fmt;
use std::io::Write;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

use fmi::fmi2::binding as b;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::schema::ScalarVariableElement;
use fmi::traits::FmiImport;
use serde_json::json;

use crate::scenario::{Scenario, Value};

// -------------------------------------------------------------------------------------------
// Errors

/// fmi2Status names, by code.
pub const STATUS: [&str; 6] = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"];

/// An FMU answered a call with a status above fmi2Warning.
#[derive(Clone, Debug, PartialEq)]
pub struct FmuError {
    /// The instance name ("plant", "controller").
    pub fmu: String,
    /// The call, e.g. "fmi2SetReal" or "fmi2DoStep(t = 0.5, h = 1e-05)".
    pub call: String,
    /// The variables the call was about (may be empty).
    pub variables: Vec<String>,
    pub status: u32,
    /// The last messages the instance logged (oldest first), "[Status] text".
    pub messages: Vec<String>,
}

impl fmt::Display for FmuError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = if self.variables.is_empty() {
            String::new()
        } else {
            format!("({})", self.variables.join(", "))
        };
        let status = STATUS.get(self.status as usize).copied().unwrap_or("?");
        let log = if self.messages.is_empty() {
            "no message logged".to_string()
        } else {
            self.messages.join("; ")
        };
        write!(
            f,
            "{}: {}{what} returned {status}: {log}",
            self.fmu, self.call
        )
    }
}

/// Everything that can go wrong in the native master.
#[derive(Clone, Debug, PartialEq)]
pub enum Error {
    Fmu(FmuError),
    Other(String),
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Fmu(e) => e.fmt(f),
            Error::Other(s) => f.write_str(s),
        }
    }
}

impl std::error::Error for Error {}

impl From<String> for Error {
    fn from(s: String) -> Self {
        Error::Other(s)
    }
}

impl From<&str> for Error {
    fn from(s: &str) -> Self {
        Error::Other(s.to_string())
    }
}

impl From<FmuError> for Error {
    fn from(e: FmuError) -> Self {
        Error::Fmu(e)
    }
}

pub type Result<T> = std::result::Result<T, Error>;

// -------------------------------------------------------------------------------------------
// The FMUs' log messages
//
// The logger callback handed to the FMUs is fmi-sys's C function `callback_logger_handler`
// (a printf-style variadic function cannot be written in stable Rust); it formats the message
// and forwards it to the `log` crate with the instance name as target and module path
// "logger". The logger installed here keeps the last messages per instance name in a
// thread-local buffer: the FMU calls the logger on the thread that made the call, and each
// thread has its own instances, so the same instance name on two threads does not mix.

const KEEP_MESSAGES: usize = 20;

thread_local! {
    static MESSAGES: RefCell<HashMap<String, VecDeque<String>>> = RefCell::new(HashMap::new());
}

static ECHO: AtomicBool = AtomicBool::new(false);

struct Capture;

static CAPTURE: Capture = Capture;

fn level_status(level: log::Level) -> &'static str {
    // fmi-sys maps OK -> Info, Warning -> Warn, Discard -> Trace, Error and Fatal -> Error.
    match level {
        log::Level::Info => "OK",
        log::Level::Warn => "Warning",
        log::Level::Trace => "Discard",
        log::Level::Error => "Error",
        log::Level::Debug => "Debug",
    }
}

impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }

    fn log(&self, record: &log::Record) {
        if record.module_path() != Some("logger") {
            return; // the importer's own trace output
        }
        // The C handler has undone the printf escapes (%%); FMI's '#' escape is undone here.
        let text = record.args().to_string().replace("##", "#");
        let status = level_status(record.level());
        if ECHO.load(Ordering::Relaxed) {
            eprintln!("[{status}] {}: {text}", record.target());
        }
        MESSAGES.with(|m| {
            let mut m = m.borrow_mut();
            let q = m.entry(record.target().to_string()).or_default();
            if q.len() == KEEP_MESSAGES {
                q.pop_front();
            }
            q.push_back(format!("[{status}] {text}"));
        });
    }

    fn flush(&self) {}
}

/// Install the capturing logger (once per process). Returns false if another `log` logger was
/// installed first (the FMUs' messages then go there and errors cannot quote them).
pub fn install_logger() -> bool {
    static INSTALLED: OnceLock<bool> = OnceLock::new();
    *INSTALLED.get_or_init(|| {
        let ok = log::set_logger(&CAPTURE).is_ok();
        if ok {
            log::set_max_level(log::LevelFilter::Trace);
        }
        ok
    })
}

/// Echo every FMU message to stderr as it arrives.
pub fn echo_fmu_messages(on: bool) {
    ECHO.store(on, Ordering::Relaxed);
}

/// The last messages the instance `name` logged on this thread.
pub fn messages(name: &str) -> Vec<String> {
    MESSAGES.with(|m| {
        m.borrow()
            .get(name)
            .map(|q| q.iter().cloned().collect())
            .unwrap_or_default()
    })
}

fn clear_messages(name: &str) {
    MESSAGES.with(|m| {
        m.borrow_mut().remove(name);
    });
}

// -------------------------------------------------------------------------------------------
// An imported FMU

/// The type of a variable, as the modelDescription gives it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
    String,
    Enumeration,
}

/// A variable of the modelDescription.
#[derive(Clone, Debug)]
pub struct Var {
    pub name: String,
    pub vr: u32,
    pub ty: VarType,
    /// "parameter", "input", "output", ... (the XML names)
    pub causality: String,
    pub variability: String,
    /// The start value of a Real, Integer (as f64) or Boolean (0/1) variable.
    pub start: Option<f64>,
}

/// Value references of a group of variables, with their names for error messages.
#[derive(Clone, Debug)]
pub struct Vrs {
    pub vrs: Vec<u32>,
    pub names: Vec<String>,
}

/// An FMU imported by the `fmi` crate with its binary loaded: what instances are made from.
pub struct FmuLib {
    /// The .fmu file.
    pub path: PathBuf,
    pub model_identifier: String,
    pub guid: String,
    pub generation_tool: String,
    pub can_get_and_set_fmu_state: bool,
    vars: Vec<Var>,
    by_name: HashMap<String, usize>,
    resource_uri: CString,
    // Field order matters for Drop: the library is unloaded before the extracted directory
    // (owned by `import`) is removed.
    binding: b::Fmi2Binding,
    #[allow(dead_code)]
    import: Fmi2Import,
}

impl FmuLib {
    /// Extract and parse `path` and load its Co-Simulation binary.
    pub fn load(path: &Path) -> Result<FmuLib> {
        install_logger();
        if !path.is_file() {
            return Err(format!(
                "{} does not exist: build it with `cargo run --release -p tools --bin fmu-pack -- build`",
                path.display()
            )
            .into());
        }
        let import: Fmi2Import = fmi::import::from_path(path)
            .map_err(|e| format!("importing {}: {e}", path.display()))?;
        let md = import.model_description();
        let cs = md
            .co_simulation
            .as_ref()
            .ok_or_else(|| format!("{}: the FMU does not support Co-Simulation", path.display()))?;
        let model_identifier = cs.model_identifier.clone();
        let binding = import
            .binding(&model_identifier)
            .map_err(|e| format!("{}: loading the binary: {e}", path.display()))?;
        let needed = [
            ("fmi2Instantiate", binding.fmi2Instantiate.is_ok()),
            ("fmi2FreeInstance", binding.fmi2FreeInstance.is_ok()),
            ("fmi2SetupExperiment", binding.fmi2SetupExperiment.is_ok()),
            (
                "fmi2EnterInitializationMode",
                binding.fmi2EnterInitializationMode.is_ok(),
            ),
            (
                "fmi2ExitInitializationMode",
                binding.fmi2ExitInitializationMode.is_ok(),
            ),
            ("fmi2Terminate", binding.fmi2Terminate.is_ok()),
            ("fmi2GetReal", binding.fmi2GetReal.is_ok()),
            ("fmi2SetReal", binding.fmi2SetReal.is_ok()),
            ("fmi2GetInteger", binding.fmi2GetInteger.is_ok()),
            ("fmi2SetInteger", binding.fmi2SetInteger.is_ok()),
            ("fmi2GetBoolean", binding.fmi2GetBoolean.is_ok()),
            ("fmi2SetBoolean", binding.fmi2SetBoolean.is_ok()),
            (
                "fmi2SetRealInputDerivatives",
                binding.fmi2SetRealInputDerivatives.is_ok(),
            ),
            (
                "fmi2GetRealOutputDerivatives",
                binding.fmi2GetRealOutputDerivatives.is_ok(),
            ),
            ("fmi2GetFMUstate", binding.fmi2GetFMUstate.is_ok()),
            ("fmi2SetFMUstate", binding.fmi2SetFMUstate.is_ok()),
            ("fmi2FreeFMUstate", binding.fmi2FreeFMUstate.is_ok()),
            ("fmi2DoStep", binding.fmi2DoStep.is_ok()),
        ];
        let missing: Vec<&str> = needed
            .iter()
            .filter(|(_, ok)| !ok)
            .map(|(n, _)| *n)
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "{}: the binary does not export {}",
                path.display(),
                missing.join(", ")
            )
            .into());
        }
        let mut vars = Vec::new();
        for sv in md.get_model_variables() {
            let (ty, start) = match &sv.elem {
                ScalarVariableElement::Real(r) => (VarType::Real, r.start),
                ScalarVariableElement::Integer(i) => (VarType::Integer, i.start.map(f64::from)),
                ScalarVariableElement::Boolean(x) => {
                    (VarType::Boolean, x.start.map(|s| if s { 1.0 } else { 0.0 }))
                }
                ScalarVariableElement::String => (VarType::String, None),
                ScalarVariableElement::Enumeration => (VarType::Enumeration, None),
            };
            vars.push(Var {
                name: sv.name.clone(),
                vr: sv.value_reference,
                ty,
                causality: sv.causality.to_string(),
                variability: sv
                    .variability
                    .map(|v| v.to_string())
                    .unwrap_or_else(|| "continuous".into()),
                start,
            });
        }
        let by_name = vars
            .iter()
            .enumerate()
            .map(|(i, v)| (v.name.clone(), i))
            .collect();
        let resource_uri = CString::new(import.canonical_resource_path_string())
            .map_err(|e| format!("resource location: {e}"))?;
        Ok(FmuLib {
            path: path.to_path_buf(),
            model_identifier,
            guid: md.guid.clone(),
            generation_tool: md.generation_tool.clone().unwrap_or_default(),
            can_get_and_set_fmu_state: cs.can_get_and_set_fmu_state.unwrap_or(false),
            vars,
            by_name,
            resource_uri,
            binding,
            import,
        })
    }

    pub fn variables(&self) -> &[Var] {
        &self.vars
    }

    /// A variable by name; the error lists the FMU's variables.
    pub fn var(&self, name: &str) -> Result<&Var> {
        match self.by_name.get(name) {
            Some(&i) => Ok(&self.vars[i]),
            None => Err(format!(
                "{}: no variable '{name}' (have: {})",
                self.model_identifier,
                self.vars
                    .iter()
                    .map(|v| v.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
            .into()),
        }
    }

    /// Value references of variables of type `ty`, by name.
    pub fn vrs(&self, names: &[&str], ty: VarType) -> Result<Vrs> {
        let mut vrs = Vec::with_capacity(names.len());
        for name in names {
            let v = self.var(name)?;
            if v.ty != ty {
                return Err(format!(
                    "{}: '{name}' is a {:?} variable, not {ty:?}",
                    self.model_identifier, v.ty
                )
                .into());
            }
            vrs.push(v.vr);
        }
        Ok(Vrs {
            vrs,
            names: names.iter().map(|s| s.to_string()).collect(),
        })
    }

    /// fmi2Instantiate a Co-Simulation instance named `name` (on this thread: it stays here).
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Instance<'_>> {
        clear_messages(name);
        let cname = CString::new(name).map_err(|e| format!("instance name: {e}"))?;
        let guid = CString::new(self.guid.as_str()).map_err(|e| format!("guid: {e}"))?;
        let callbacks = Box::new(b::fmi2CallbackFunctions {
            logger: Some(b::logger::callback_logger_handler),
            allocateMemory: Some(calloc),
            freeMemory: Some(free),
            stepFinished: None,
            componentEnvironment: std::ptr::null_mut(),
        });
        // SAFETY: the strings and the callbacks outlive the call (the FMU copies them; the
        // callbacks are kept with the instance anyway).
        let c = unsafe {
            self.binding.fmi2Instantiate(
                cname.as_ptr(),
                b::fmi2Type_fmi2CoSimulation,
                guid.as_ptr(),
                self.resource_uri.as_ptr(),
                &*callbacks,
                0,
                logging_on as b::fmi2Boolean,
            )
        };
        if c.is_null() {
            return Err(FmuError {
                fmu: name.to_string(),
                call: "fmi2Instantiate".into(),
                variables: vec![],
                status: b::fmi2Status_fmi2Error,
                messages: messages(name),
            }
            .into());
        }
        Ok(Instance {
            lib: self,
            name: name.to_string(),
            c,
            _callbacks: callbacks,
            stepping: false,
            states: Vec::new(),
            _not_send: PhantomData,
        })
    }
}

extern "C" {
    fn calloc(nobj: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}

/// A saved FMU state (fmi2GetFMUstate), owned by its instance and freed with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateId(usize);

/// One instance of an FMU, driven through the raw binding. Not `Send`.
pub struct Instance<'a> {
    lib: &'a FmuLib,
    pub name: String,
    c: b::fmi2Component,
    _callbacks: Box<b::fmi2CallbackFunctions>,
    stepping: bool,
    states: Vec<b::fmi2FMUstate>,
    _not_send: PhantomData<*mut ()>,
}

impl Drop for Instance<'_> {
    fn drop(&mut self) {
        // SAFETY: the component and the states came from this library and are freed once.
        unsafe {
            if self.stepping {
                self.lib.binding.fmi2Terminate(self.c);
            }
            for s in &mut self.states {
                self.lib.binding.fmi2FreeFMUstate(self.c, s);
            }
            self.lib.binding.fmi2FreeInstance(self.c);
        }
    }
}

/// fmi2GetXXX / fmi2SetXXX for one C type: one call, the status checked with the names.
macro_rules! get_set {
    ($get:ident, $set:ident, $t:ty, $fget:ident, $fset:ident) => {
        #[inline]
        pub fn $get(&mut self, v: &Vrs, out: &mut [$t]) -> Result<()> {
            assert_eq!(v.vrs.len(), out.len());
            let st = unsafe {
                self.lib
                    .binding
                    .$fget(self.c, v.vrs.as_ptr(), v.vrs.len(), out.as_mut_ptr())
            };
            self.check(st, stringify!($fget), &v.names)
        }

        #[inline]
        pub fn $set(&mut self, v: &Vrs, values: &[$t]) -> Result<()> {
            assert_eq!(v.vrs.len(), values.len());
            let st = unsafe {
                self.lib
                    .binding
                    .$fset(self.c, v.vrs.as_ptr(), v.vrs.len(), values.as_ptr())
            };
            self.check(st, stringify!($fset), &v.names)
        }
    };
}

impl Instance<'_> {
    pub fn lib(&self) -> &FmuLib {
        self.lib
    }

    #[cold]
    #[inline(never)]
    fn error(&self, status: b::fmi2Status, call: &str, variables: &[String]) -> Error {
        Error::Fmu(FmuError {
            fmu: self.name.clone(),
            call: call.to_string(),
            variables: variables.to_vec(),
            status,
            messages: messages(&self.name),
        })
    }

    #[inline(always)]
    fn check(&self, status: b::fmi2Status, call: &str, variables: &[String]) -> Result<()> {
        if status > b::fmi2Status_fmi2Warning {
            Err(self.error(status, call, variables))
        } else {
            Ok(())
        }
    }

    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start: f64,
        stop: Option<f64>,
    ) -> Result<()> {
        let st = unsafe {
            self.lib.binding.fmi2SetupExperiment(
                self.c,
                tolerance.is_some() as b::fmi2Boolean,
                tolerance.unwrap_or(0.0),
                start,
                stop.is_some() as b::fmi2Boolean,
                stop.unwrap_or(0.0),
            )
        };
        self.check(st, "fmi2SetupExperiment", &[])
    }

    pub fn enter_initialization_mode(&mut self) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2EnterInitializationMode(self.c) };
        self.check(st, "fmi2EnterInitializationMode", &[])
    }

    pub fn exit_initialization_mode(&mut self) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2ExitInitializationMode(self.c) };
        self.check(st, "fmi2ExitInitializationMode", &[])?;
        self.stepping = true;
        Ok(())
    }

    get_set!(get_real, set_real, f64, fmi2GetReal, fmi2SetReal);
    get_set!(
        get_integer,
        set_integer,
        i32,
        fmi2GetInteger,
        fmi2SetInteger
    );

    pub fn get_boolean(&mut self, v: &Vrs, out: &mut [bool]) -> Result<()> {
        assert_eq!(v.vrs.len(), out.len());
        let mut raw = vec![0 as b::fmi2Boolean; out.len()];
        let st = unsafe {
            self.lib
                .binding
                .fmi2GetBoolean(self.c, v.vrs.as_ptr(), v.vrs.len(), raw.as_mut_ptr())
        };
        self.check(st, "fmi2GetBoolean", &v.names)?;
        for (o, r) in out.iter_mut().zip(raw) {
            *o = r != 0;
        }
        Ok(())
    }

    pub fn set_boolean(&mut self, v: &Vrs, values: &[bool]) -> Result<()> {
        assert_eq!(v.vrs.len(), values.len());
        let raw: Vec<b::fmi2Boolean> = values.iter().map(|&x| x as b::fmi2Boolean).collect();
        let st = unsafe {
            self.lib
                .binding
                .fmi2SetBoolean(self.c, v.vrs.as_ptr(), v.vrs.len(), raw.as_ptr())
        };
        self.check(st, "fmi2SetBoolean", &v.names)
    }

    /// fmi2SetRealInputDerivatives: `v` lists the variable once per entry of `orders`.
    #[inline]
    pub fn set_real_input_derivatives(
        &mut self,
        v: &Vrs,
        orders: &[i32],
        values: &[f64],
    ) -> Result<()> {
        assert!(v.vrs.len() == orders.len() && orders.len() == values.len());
        let st = unsafe {
            self.lib.binding.fmi2SetRealInputDerivatives(
                self.c,
                v.vrs.as_ptr(),
                v.vrs.len(),
                orders.as_ptr(),
                values.as_ptr(),
            )
        };
        self.check(st, "fmi2SetRealInputDerivatives", &v.names[..1])
    }

    /// fmi2GetRealOutputDerivatives: `v` lists the variable once per entry of `orders`.
    #[inline]
    pub fn get_real_output_derivatives(
        &mut self,
        v: &Vrs,
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<()> {
        assert!(v.vrs.len() == orders.len() && orders.len() == out.len());
        let st = unsafe {
            self.lib.binding.fmi2GetRealOutputDerivatives(
                self.c,
                v.vrs.as_ptr(),
                v.vrs.len(),
                orders.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        self.check(st, "fmi2GetRealOutputDerivatives", &v.names[..1])
    }

    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64, no_set_prior: bool) -> Result<()> {
        let st = unsafe {
            self.lib
                .binding
                .fmi2DoStep(self.c, t, h, no_set_prior as b::fmi2Boolean)
        };
        if st > b::fmi2Status_fmi2Warning {
            let call = format!("fmi2DoStep(t = {}, h = {})", fmt_g(t, 9), fmt_g(h, 6));
            return Err(self.error(st, &call, &[]));
        }
        Ok(())
    }

    /// fmi2GetFMUstate into a new state owned by this instance.
    pub fn get_fmu_state(&mut self) -> Result<StateId> {
        if !self.lib.can_get_and_set_fmu_state {
            return Err(format!(
                "{}: the FMU does not declare canGetAndSetFMUstate",
                self.name
            )
            .into());
        }
        let mut s: b::fmi2FMUstate = std::ptr::null_mut();
        let st = unsafe { self.lib.binding.fmi2GetFMUstate(self.c, &mut s) };
        self.check(st, "fmi2GetFMUstate", &[])?;
        if s.is_null() {
            return Err(format!("{}: fmi2GetFMUstate returned a null state", self.name).into());
        }
        self.states.push(s);
        Ok(StateId(self.states.len() - 1))
    }

    /// fmi2SetFMUstate from a state this instance saved.
    pub fn set_fmu_state(&mut self, id: StateId) -> Result<()> {
        let s = *self
            .states
            .get(id.0)
            .ok_or_else(|| format!("{}: no saved FMU state {}", self.name, id.0))?;
        let st = unsafe { self.lib.binding.fmi2SetFMUstate(self.c, s) };
        self.check(st, "fmi2SetFMUstate", &[])
    }

    /// Set a parameter by name from a scenario value (before initialization).
    pub fn set_parameter(&mut self, name: &str, value: &Value) -> Result<()> {
        let var = self.lib.var(name)?.clone();
        let v = Vrs {
            vrs: vec![var.vr],
            names: vec![name.to_string()],
        };
        match (var.ty, value) {
            (VarType::Real, Value::Number(x)) => self.set_real(&v, &[*x]),
            (VarType::Real, Value::Bool(x)) => self.set_real(&v, &[*x as i32 as f64]),
            (VarType::Integer, Value::Number(x)) if x.fract() == 0.0 => {
                self.set_integer(&v, &[*x as i32])
            }
            (VarType::Integer, Value::Bool(x)) => self.set_integer(&v, &[*x as i32]),
            (VarType::Boolean, Value::Bool(x)) => self.set_boolean(&v, &[*x]),
            (VarType::Boolean, Value::Number(x)) => self.set_boolean(&v, &[*x != 0.0]),
            (ty, value) => Err(format!(
                "{}: '{name}' is a {ty:?} variable and cannot be set to {value:?}",
                self.name
            )
            .into()),
        }
    }
}

// -------------------------------------------------------------------------------------------
// The loop

pub const MEASURED: [&str; 4] = ["x", "v", "acc", "i"];
pub const TRACE_COLUMNS: [&str; 13] = [
    "t", "cycle", "x", "v", "acc", "i", "u", "x_ref", "v_ref", "a_ref", "z1", "z2", "z3",
];
pub const CONTROLLER_TRACE: [&str; 7] = ["u", "x_ref", "v_ref", "a_ref", "z1", "z2", "z3"];
pub const CYCLE_REALS: [&str; 10] = [
    "K1",
    "K2",
    "K3",
    "k",
    "K1_candidate",
    "K2_candidate",
    "K3_candidate",
    "k_candidate",
    "Q",
    "Q_first",
];
pub const CYCLE_COLUMNS: [&str; 16] = [
    "cycle",
    "K1",
    "K2",
    "K3",
    "k",
    "K1_candidate",
    "K2_candidate",
    "K3_candidate",
    "k_candidate",
    "gains_rejected",
    "Q",
    "z1_end",
    "z2_end",
    "z3_end",
    "x_end",
    "v_end",
];

/// One row of cycles.csv.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleRow {
    pub cycle: usize,
    /// K1, K2, K3, k, K1_candidate, K2_candidate, K3_candidate, k_candidate the cycle ran with.
    pub gains: [f64; 8],
    pub gains_rejected: bool,
    pub q: f64,
    pub z_end: [f64; 3],
    pub x_end: f64,
    pub v_end: f64,
}

impl CycleRow {
    pub fn values(&self) -> [f64; 15] {
        let g = self.gains;
        [
            g[0],
            g[1],
            g[2],
            g[3],
            g[4],
            g[5],
            g[6],
            g[7],
            self.gains_rejected as i32 as f64,
            self.q,
            self.z_end[0],
            self.z_end[1],
            self.z_end[2],
            self.x_end,
            self.v_end,
        ]
    }
}

/// One row of trace.csv: t, cycle, x, v, acc, i, then the controller's CONTROLLER_TRACE.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceRow {
    pub t: f64,
    pub cycle: usize,
    pub y: [f64; 4],
    pub rec: [f64; 7],
}

/// Options of the loop that are not in the scenario.
#[derive(Clone, Debug)]
pub struct Options {
    pub progress: bool,
    /// loggingOn at fmi2Instantiate (the FMUs then also log events).
    pub fmu_logging: bool,
    /// The noSetFMUStatePriorToCurrentPoint argument of fmi2DoStep (true, as master.py,
    /// unless states are restored later: branch mode).
    pub no_set_prior: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            progress: true,
            fmu_logging: false,
            no_set_prior: true,
        }
    }
}

struct Handles {
    y_plant: Vrs,
    y_controller: Vrs,
    u_controller: Vrs,
    u_plant: Vrs,
    du_controller: Vrs,
    du_plant: Vrs,
    cycle_plant: Vrs,
    cycle_controller: Vrs,
    record: Vrs,
    cycle_reals: Vrs,
    z: Vrs,
    gains_rejected: Vrs,
}

const ORDERS: [i32; 2] = [1, 2];

/// What the master itself carries from step to step (saved with the FMU states in branch
/// mode).
#[derive(Clone, Debug, PartialEq)]
pub struct MasterState {
    pub h: f64,
    pub steps: usize,
    /// Time base: t = t0 + (k_total - k0) * h; (0, 0) gives master.py's t = k_total * h.
    pub t0: f64,
    pub k0: u64,
    pub k_total: u64,
    /// Cycles completed.
    pub cycle: usize,
    pub gains_now: [f64; 10],
    pub rejected_now: bool,
}

/// Saved FMU states of both instances plus the master's state.
#[derive(Clone, Debug)]
pub struct Saved {
    plant: StateId,
    controller: StateId,
    pub master: MasterState,
}

/// Plant and controller, initialized, in the Gauss–Seidel loop of master.py.
pub struct Cosim<'a> {
    pub plant: Instance<'a>,
    pub controller: Instance<'a>,
    pub cycle_time: f64,
    pub state: MasterState,
    no_set_prior: bool,
    handles: Handles,
}

/// The number of steps of h in a cycle, as master.py computes it (Python's round is
/// round-half-even), and the check that h divides the cycle.
pub fn steps_per_cycle(cycle_time: f64, h: f64) -> Result<usize> {
    if !(h > 0.0 && h.is_finite()) {
        return Err(format!("step_size {h} s must be positive").into());
    }
    let steps = (cycle_time / h).round_ties_even();
    let a = steps * h;
    if steps < 1.0 || (a - cycle_time).abs() > 1e-9 * a.abs().max(cycle_time.abs()) {
        return Err(format!(
            "step_size {} s does not divide cycle_time {} s",
            py_repr(h),
            py_repr(cycle_time)
        )
        .into());
    }
    Ok(steps as usize)
}

/// The cycle time the controller runs with: the scenario's, else the FMU's start value.
pub fn cycle_time(scenario: &Scenario, controller: &FmuLib) -> Result<f64> {
    match scenario.controller.get("cycle_time") {
        Some(Value::Number(x)) => Ok(*x),
        Some(v) => Err(format!("controller cycle_time = {v:?} is not a number").into()),
        None => controller
            .var("cycle_time")?
            .start
            .ok_or_else(|| "controller: cycle_time has no start value".into()),
    }
}

impl<'a> Cosim<'a> {
    /// Instantiate both FMUs, set the scenario's parameters, and initialize them with the
    /// initial exchange in Initialization Mode, exactly as master.py does.
    pub fn new(
        plant_lib: &'a FmuLib,
        controller_lib: &'a FmuLib,
        scenario: &Scenario,
        opts: &Options,
    ) -> Result<Cosim<'a>> {
        let h = scenario.step_size;
        let cycle_time = cycle_time(scenario, controller_lib)?;
        let steps = steps_per_cycle(cycle_time, h)?;
        let mut plant = plant_lib.instantiate("plant", opts.fmu_logging)?;
        let mut controller = controller_lib.instantiate("controller", opts.fmu_logging)?;
        for (fmu, params) in [
            (&mut plant, &scenario.plant),
            (&mut controller, &scenario.controller),
        ] {
            fmu.setup_experiment(None, 0.0, None)?;
            for (name, value) in params {
                fmu.set_parameter(name, value)?;
            }
            fmu.enter_initialization_mode()?;
        }
        use VarType::*;
        let u2 = ["u", "u"];
        let handles = Handles {
            y_plant: plant_lib.vrs(&MEASURED, Real)?,
            y_controller: controller_lib.vrs(&MEASURED, Real)?,
            u_controller: controller_lib.vrs(&["u"], Real)?,
            u_plant: plant_lib.vrs(&["u"], Real)?,
            du_controller: controller_lib.vrs(&u2, Real)?,
            du_plant: plant_lib.vrs(&u2, Real)?,
            cycle_plant: plant_lib.vrs(&["cycle"], Integer)?,
            cycle_controller: controller_lib.vrs(&["cycle"], Integer)?,
            record: controller_lib.vrs(&CONTROLLER_TRACE, Real)?,
            cycle_reals: controller_lib.vrs(&CYCLE_REALS, Real)?,
            z: controller_lib.vrs(&["z1", "z2", "z3"], Real)?,
            gains_rejected: controller_lib.vrs(&["gains_rejected"], Boolean)?,
        };
        let hd = &handles;
        // Initialization Mode: plant outputs -> controller inputs -> controller u -> plant u.
        let mut y = [0.0; 4];
        plant.get_real(&hd.y_plant, &mut y)?;
        controller.set_real(&hd.y_controller, &y)?;
        let mut u = [0.0];
        controller.get_real(&hd.u_controller, &mut u)?;
        plant.set_real(&hd.u_plant, &u)?;
        plant.exit_initialization_mode()?;
        controller.exit_initialization_mode()?;
        let mut du = [0.0; 2];
        controller.get_real_output_derivatives(&hd.du_controller, &ORDERS, &mut du)?;
        plant.set_real_input_derivatives(&hd.du_plant, &ORDERS, &du)?;
        let mut gains_now = [0.0; 10];
        controller.get_real(&hd.cycle_reals, &mut gains_now)?;
        let mut rejected = [false];
        controller.get_boolean(&hd.gains_rejected, &mut rejected)?;
        Ok(Cosim {
            plant,
            controller,
            cycle_time,
            state: MasterState {
                h,
                steps,
                t0: 0.0,
                k0: 0,
                k_total: 0,
                cycle: 0,
                gains_now,
                rejected_now: rejected[0],
            },
            no_set_prior: opts.no_set_prior,
            handles,
        })
    }

    /// Continue with communication step `h` from the current time (branch mode).
    pub fn set_step_size(&mut self, h: f64) -> Result<()> {
        let steps = steps_per_cycle(self.cycle_time, h)?;
        let s = &mut self.state;
        if h != s.h {
            s.t0 = s.t0 + (s.k_total - s.k0) as f64 * s.h;
            s.k0 = s.k_total;
            s.h = h;
            s.steps = steps;
        }
        Ok(())
    }

    /// fmi2GetFMUstate of both FMUs, with the master's state.
    pub fn save(&mut self) -> Result<Saved> {
        Ok(Saved {
            plant: self.plant.get_fmu_state()?,
            controller: self.controller.get_fmu_state()?,
            master: self.state.clone(),
        })
    }

    /// fmi2SetFMUstate of both FMUs and the master's state back to `saved`.
    pub fn restore(&mut self, saved: &Saved) -> Result<()> {
        self.plant.set_fmu_state(saved.plant)?;
        self.controller.set_fmu_state(saved.controller)?;
        self.state = saved.master.clone();
        Ok(())
    }

    /// Run `n` more cycles; append their rows to `cycles` and the recorded samples to `trace`
    /// (every `record_every` macro steps of the cycles in `record_cycles`, all if empty).
    pub fn run_cycles(
        &mut self,
        n: usize,
        record_every: usize,
        record_cycles: &BTreeSet<usize>,
        cycles: &mut Vec<CycleRow>,
        trace: &mut Vec<TraceRow>,
        bar: Option<&indicatif::ProgressBar>,
    ) -> Result<()> {
        let hd = &self.handles;
        let plant = &mut self.plant;
        let controller = &mut self.controller;
        let s = &mut self.state;
        let (h, steps, t0, k0) = (s.h, s.steps, s.t0, s.k0);
        let no_set_prior = self.no_set_prior;
        let mut y = [0.0; 4];
        let mut u = [0.0];
        let mut du = [0.0; 2];
        let mut z = [0.0; 3];
        let mut rec = [0.0; 7];
        for _ in 0..n {
            let cycle = s.cycle + 1;
            let record =
                record_every > 0 && (record_cycles.is_empty() || record_cycles.contains(&cycle));
            let mut z_end = [f64::NAN; 3];
            let mut y_end = [f64::NAN; 4];
            let c = [cycle as i32];
            for k in 0..steps {
                let t = t0 + (s.k_total - k0) as f64 * h;
                if k == steps - 1 {
                    // The step that ends at the cycle boundary carries the event.
                    plant.set_integer(&hd.cycle_plant, &c)?;
                    controller.set_integer(&hd.cycle_controller, &c)?;
                }
                plant.do_step(t, h, no_set_prior)?;
                plant.get_real(&hd.y_plant, &mut y)?;
                controller.set_real(&hd.y_controller, &y)?;
                controller.do_step(t, h, no_set_prior)?;
                controller.get_real(&hd.u_controller, &mut u)?;
                plant.set_real(&hd.u_plant, &u)?;
                controller.get_real_output_derivatives(&hd.du_controller, &ORDERS, &mut du)?;
                plant.set_real_input_derivatives(&hd.du_plant, &ORDERS, &du)?;
                s.k_total += 1;
                if k + 2 == steps || steps == 1 {
                    // The last communication point before the reset: the cycle's end.
                    controller.get_real(&hd.z, &mut z)?;
                    z_end = z;
                    y_end = y;
                }
                if record && (k + 1) % record_every == 0 && k != steps - 1 {
                    controller.get_real(&hd.record, &mut rec)?;
                    trace.push(TraceRow {
                        t: t + h,
                        cycle,
                        y,
                        rec,
                    });
                }
            }
            let mut after = [0.0; 10];
            controller.get_real(&hd.cycle_reals, &mut after)?;
            let g = &s.gains_now;
            cycles.push(CycleRow {
                cycle,
                gains: [g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7]],
                gains_rejected: s.rejected_now,
                q: after[8],
                z_end,
                x_end: y_end[0],
                v_end: y_end[1],
            });
            let mut rejected = [false];
            controller.get_boolean(&hd.gains_rejected, &mut rejected)?;
            s.gains_now = after;
            s.rejected_now = rejected[0];
            s.cycle = cycle;
            if let Some(bar) = bar {
                bar.set_message(format!(
                    "Q={}, K1={}",
                    fmt_g(after[8], 4),
                    fmt_g(after[0], 4)
                ));
                bar.inc(1);
            }
        }
        Ok(())
    }
}

// -------------------------------------------------------------------------------------------
// A whole run, as master.run

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Timing {
    pub macro_steps: u64,
    pub loop_seconds: f64,
    pub us_per_macro_step: f64,
    pub seconds_per_cycle: f64,
    pub total_seconds: f64,
    pub strict: bool,
    /// Peak resident memory of the process so far (VmHWM) [KiB].
    pub peak_rss_kib: Option<u64>,
}

#[derive(Clone, Debug)]
pub struct RunOutput {
    pub scenario: Scenario,
    pub cycles: Vec<CycleRow>,
    pub trace: Vec<TraceRow>,
    pub timing: Timing,
}

impl RunOutput {
    pub fn q(&self) -> Vec<f64> {
        self.cycles.iter().map(|c| c.q).collect()
    }
}

/// A progress bar over cycles (hidden when stderr is not a terminal).
pub fn progress_bar(total: u64, name: &str, enabled: bool) -> Option<indicatif::ProgressBar> {
    if !enabled {
        return None;
    }
    let bar = indicatif::ProgressBar::new(total);
    let style = indicatif::ProgressStyle::with_template(
        "{prefix} {bar:30} {pos}/{len} cycles [{elapsed_precise}<{eta_precise}] {msg}",
    )
    .expect("valid template");
    bar.set_style(style);
    bar.set_prefix(name.to_string());
    Some(bar)
}

/// Peak resident set size of this process [KiB] (VmHWM in /proc/self/status).
pub fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
}

pub fn record_set(scenario: &Scenario) -> BTreeSet<usize> {
    scenario.record_cycles.iter().copied().collect()
}

/// Run the scenario on already loaded FMUs.
pub fn run_loaded(
    plant: &FmuLib,
    controller: &FmuLib,
    scenario: &Scenario,
    opts: &Options,
) -> Result<RunOutput> {
    let t_wall = Instant::now();
    let mut cosim = Cosim::new(plant, controller, scenario, opts)?;
    let mut cycles = Vec::with_capacity(scenario.cycles);
    let mut trace = Vec::new();
    let bar = progress_bar(scenario.cycles as u64, &scenario.name, opts.progress);
    let t_loop = Instant::now();
    let result = cosim.run_cycles(
        scenario.cycles,
        scenario.record_every,
        &record_set(scenario),
        &mut cycles,
        &mut trace,
        bar.as_ref(),
    );
    let loop_s = t_loop.elapsed().as_secs_f64();
    if let Some(bar) = bar {
        bar.finish();
    }
    result?;
    let n_steps = (scenario.cycles * cosim.state.steps) as u64;
    drop(cosim);
    let timing = Timing {
        macro_steps: n_steps,
        loop_seconds: loop_s,
        us_per_macro_step: 1e6 * loop_s / n_steps.max(1) as f64,
        seconds_per_cycle: loop_s / scenario.cycles.max(1) as f64,
        total_seconds: t_wall.elapsed().as_secs_f64(),
        strict: false,
        peak_rss_kib: vm_hwm_kib(),
    };
    Ok(RunOutput {
        scenario: scenario.clone(),
        cycles,
        trace,
        timing,
    })
}

/// The FMUs of the project in dist/.
pub fn default_fmus() -> (PathBuf, PathBuf) {
    let dist = crate::workspace_root().join("dist");
    (
        dist.join("em_actuator.fmu"),
        dist.join("mes_controller.fmu"),
    )
}

/// Load both FMUs and run the scenario (master.run).
pub fn run(
    scenario: &Scenario,
    plant_fmu: &Path,
    controller_fmu: &Path,
    opts: &Options,
) -> Result<(RunOutput, FmuInfo)> {
    let plant = FmuLib::load(plant_fmu)?;
    let controller = FmuLib::load(controller_fmu)?;
    let out = run_loaded(&plant, &controller, scenario, opts)?;
    Ok((out, FmuInfo::of(&plant, &controller)))
}

// -------------------------------------------------------------------------------------------
// Branching from saved FMU states

/// A continuation from the warm-up state: a number of further cycles, optionally another
/// communication step and new values of tunable parameters (set after the restore, before the
/// variant's first step). The learning parameters of the controller are `fixed`; its only
/// tunable ones are the external gains K1_external..k_external (with external_gains = true,
/// applied from the next cycle start). Setting a fixed parameter is refused with the list of
/// the FMU's tunable ones.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    pub name: String,
    pub cycles: usize,
    pub step_size: Option<f64>,
    /// (FMU: "plant" or "controller", parameter name, value).
    pub params: Vec<(String, String, Value)>,
}

impl Variant {
    /// "NAME:cycles=N[,step_size=H][,[plant.|controller.]PARAM=VALUE...]" (or "NAME:N").
    pub fn parse(spec: &str) -> Result<Variant> {
        let (name, rest) = spec.split_once(':').ok_or_else(|| {
            format!("variant '{spec}': expected NAME:cycles=N[,step_size=H][,PARAM=VALUE]")
        })?;
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(format!("variant '{spec}': the name must be [A-Za-z0-9._-]+").into());
        }
        let mut v = Variant {
            name: name.to_string(),
            cycles: 0,
            step_size: None,
            params: Vec::new(),
        };
        for item in rest.split(',') {
            let (key, value) = item.split_once('=').unwrap_or(("cycles", item));
            let (key, value) = (key.trim(), value.trim());
            let bad = || format!("variant '{spec}': bad value '{value}' for {key}");
            match key {
                "cycles" => v.cycles = value.parse().map_err(|_| bad())?,
                "step_size" | "h" => v.step_size = Some(value.parse().map_err(|_| bad())?),
                _ => {
                    let (fmu, param) = match key.split_once('.') {
                        Some((f @ ("plant" | "controller"), p)) => (f, p),
                        Some(_) => {
                            return Err(format!(
                                "variant '{spec}': '{key}': prefix a parameter with plant. or controller."
                            )
                            .into())
                        }
                        None => ("controller", key),
                    };
                    let value = match value {
                        "true" => Value::Bool(true),
                        "false" => Value::Bool(false),
                        x => Value::Number(x.parse().map_err(|_| bad())?),
                    };
                    v.params.push((fmu.to_string(), param.to_string(), value));
                }
            }
        }
        if v.cycles == 0 {
            return Err(format!("variant '{spec}': cycles must be at least 1").into());
        }
        Ok(v)
    }
}

/// Is `name` a tunable parameter of `lib` (settable in Step Mode)? The error lists the
/// FMU's tunable parameters.
pub fn check_tunable(lib: &FmuLib, fmu: &str, name: &str) -> Result<()> {
    let var = lib.var(name)?;
    if var.causality == "parameter" && var.variability == "tunable" {
        return Ok(());
    }
    let tunable: Vec<&str> = lib
        .variables()
        .iter()
        .filter(|v| v.causality == "parameter" && v.variability == "tunable")
        .map(|v| v.name.as_str())
        .collect();
    Err(format!(
        "{fmu}: '{name}' is a {} {} variable and cannot be set after initialization; \
         tunable parameters of this FMU: {}",
        var.variability,
        var.causality,
        if tunable.is_empty() {
            "none".to_string()
        } else {
            tunable.join(", ")
        }
    )
    .into())
}

impl Cosim<'_> {
    /// Set a tunable parameter in Step Mode (refused with the FMU's tunable ones if `name`
    /// is not tunable).
    pub fn set_tunable(&mut self, fmu: &str, name: &str, value: &Value) -> Result<()> {
        let inst = match fmu {
            "plant" => &mut self.plant,
            "controller" => &mut self.controller,
            other => return Err(format!("no FMU '{other}' (plant, controller)").into()),
        };
        check_tunable(inst.lib(), fmu, name)?;
        inst.set_parameter(name, value)
    }
}

#[derive(Clone, Debug)]
pub struct BranchOutput {
    pub warmup: RunOutput,
    pub variants: Vec<(Variant, RunOutput)>,
    /// Seconds to save both FMU states, and per restore.
    pub save_seconds: f64,
    pub restore_seconds: Vec<f64>,
}

/// Warm up `warmup` cycles, save both FMUs' states, then run every variant from the restored
/// states (in the given order, each from the same saved point).
pub fn branch_loaded(
    plant: &FmuLib,
    controller: &FmuLib,
    scenario: &Scenario,
    warmup: usize,
    variants: &[Variant],
    opts: &Options,
) -> Result<BranchOutput> {
    let t_wall = Instant::now();
    let opts = Options {
        no_set_prior: false,
        ..opts.clone()
    };
    // Refuse a variant that sets a fixed parameter before spending the warm-up.
    for v in variants {
        for (fmu, name, _) in &v.params {
            let lib = if fmu == "plant" { plant } else { controller };
            check_tunable(lib, fmu, name).map_err(|e| format!("variant {}: {e}", v.name))?;
        }
    }
    let mut cosim = Cosim::new(plant, controller, scenario, &opts)?;
    let records = record_set(scenario);
    let timing_of = |cycles: usize, steps: u64, loop_s: f64, total: f64| Timing {
        macro_steps: steps,
        loop_seconds: loop_s,
        us_per_macro_step: 1e6 * loop_s / steps.max(1) as f64,
        seconds_per_cycle: loop_s / cycles.max(1) as f64,
        total_seconds: total,
        strict: false,
        peak_rss_kib: vm_hwm_kib(),
    };
    let mut cycles = Vec::new();
    let mut trace = Vec::new();
    let bar = progress_bar(
        warmup as u64,
        &format!("{} warm-up", scenario.name),
        opts.progress,
    );
    let t = Instant::now();
    let r = cosim.run_cycles(
        warmup,
        scenario.record_every,
        &records,
        &mut cycles,
        &mut trace,
        bar.as_ref(),
    );
    if let Some(bar) = bar {
        bar.finish();
    }
    r?;
    let loop_s = t.elapsed().as_secs_f64();
    let warm = RunOutput {
        scenario: Scenario {
            cycles: warmup,
            ..scenario.clone()
        },
        cycles,
        trace,
        timing: timing_of(
            warmup,
            cosim.state.k_total,
            loop_s,
            t_wall.elapsed().as_secs_f64(),
        ),
    };
    let t = Instant::now();
    let saved = cosim.save()?;
    let save_seconds = t.elapsed().as_secs_f64();
    let mut out = Vec::new();
    let mut restore_seconds = Vec::new();
    for v in variants {
        let t = Instant::now();
        cosim.restore(&saved)?;
        restore_seconds.push(t.elapsed().as_secs_f64());
        if let Some(h) = v.step_size {
            cosim.set_step_size(h)?;
        }
        for (fmu, name, value) in &v.params {
            cosim.set_tunable(fmu, name, value)?;
        }
        let k_start = cosim.state.k_total;
        let mut cycles = Vec::new();
        let mut trace = Vec::new();
        let bar = progress_bar(
            v.cycles as u64,
            &format!("{} {}", scenario.name, v.name),
            opts.progress,
        );
        let t = Instant::now();
        let r = cosim.run_cycles(
            v.cycles,
            scenario.record_every,
            &records,
            &mut cycles,
            &mut trace,
            bar.as_ref(),
        );
        if let Some(bar) = bar {
            bar.finish();
        }
        r?;
        let loop_s = t.elapsed().as_secs_f64();
        let sc = Scenario {
            name: format!("{}-{}", scenario.name, v.name),
            step_size: cosim.state.h,
            cycles: v.cycles,
            ..scenario.clone()
        };
        out.push((
            v.clone(),
            RunOutput {
                scenario: sc,
                cycles,
                trace,
                timing: timing_of(v.cycles, cosim.state.k_total - k_start, loop_s, loop_s),
            },
        ));
    }
    Ok(BranchOutput {
        warmup: warm,
        variants: out,
        save_seconds,
        restore_seconds,
    })
}

// -------------------------------------------------------------------------------------------
// Output files, as master.write

/// Where an FMU came from, for run.json.
#[derive(Clone, Debug)]
pub struct FmuInfo {
    pub entries: Vec<(String, String, String, String)>, // name, path, guid, generationTool
}

impl FmuInfo {
    pub fn of(plant: &FmuLib, controller: &FmuLib) -> FmuInfo {
        let root = crate::workspace_root();
        let rel = |p: &Path| {
            let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
            abs.strip_prefix(&root)
                .map(|r| r.display().to_string())
                .unwrap_or_else(|_| abs.display().to_string())
        };
        FmuInfo {
            entries: [("plant", plant), ("controller", controller)]
                .iter()
                .map(|(n, l)| {
                    (
                        n.to_string(),
                        rel(&l.path),
                        l.guid.clone(),
                        l.generation_tool.clone(),
                    )
                })
                .collect(),
        }
    }
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::Other(format!("{}: {e}", path.display()))
}

/// Write cycles.csv as master.py does.
pub fn write_cycles(path: &Path, cycles: &[CycleRow]) -> Result<()> {
    let mut s = CYCLE_COLUMNS.join(",");
    s.push('\n');
    for c in cycles {
        s.push_str(&c.cycle.to_string());
        for (i, v) in c.values().iter().enumerate() {
            s.push(',');
            if i == 8 {
                s.push_str(if c.gains_rejected { "1" } else { "0" });
            } else {
                s.push_str(&py_repr(*v));
            }
        }
        s.push('\n');
    }
    std::fs::write(path, s).map_err(io_err(path))
}

/// Write trace.csv as master.py does.
pub fn write_trace(path: &Path, trace: &[TraceRow]) -> Result<()> {
    let f = std::fs::File::create(path).map_err(io_err(path))?;
    let mut w = std::io::BufWriter::new(f);
    let mut line = TRACE_COLUMNS.join(",");
    line.push('\n');
    for r in trace {
        line.push_str(&py_repr(r.t));
        line.push(',');
        line.push_str(&r.cycle.to_string());
        for v in r.y.iter().chain(r.rec.iter()) {
            line.push(',');
            line.push_str(&py_repr(*v));
        }
        line.push('\n');
        if line.len() > 1 << 16 {
            w.write_all(line.as_bytes()).map_err(io_err(path))?;
            line.clear();
        }
    }
    w.write_all(line.as_bytes()).map_err(io_err(path))?;
    w.flush().map_err(io_err(path))
}

/// trace.csv, cycles.csv and run.json (the scenario, the FMUs and the timing) in `out`.
pub fn write(out: &Path, result: &RunOutput, fmus: Option<&FmuInfo>) -> Result<()> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    write_trace(&out.join("trace.csv"), &result.trace)?;
    write_cycles(&out.join("cycles.csv"), &result.cycles)?;
    let mut fm = serde_json::Map::new();
    if let Some(info) = fmus {
        for (name, path, guid, tool) in &info.entries {
            fm.insert(
                name.clone(),
                json!({"path": path, "guid": guid, "generationTool": tool}),
            );
        }
    }
    let info = json!({
        "scenario": result.scenario,
        "timing": result.timing,
        "fmus": fm,
        "master": "native (tools/src/native.rs)",
    });
    let path = out.join("run.json");
    let text = serde_json::to_string_pretty(&info).map_err(|e| e.to_string())? + "\n";
    std::fs::write(&path, text).map_err(io_err(&path))
}

// -------------------------------------------------------------------------------------------
// Number formatting

/// Python's `repr(float)`: the shortest representation that round-trips (Rust's `{:?}` is
/// the same digits) with Python's exponent style (`1e-05`, `1.5e+16`).
pub fn py_repr(x: f64) -> String {
    if x.is_nan() {
        return "nan".into();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.into();
    }
    let s = format!("{x:?}");
    match s.find('e') {
        None => s,
        Some(i) => {
            let (mantissa, exp) = (&s[..i], &s[i + 1..]);
            let (sign, digits) = match exp.strip_prefix('-') {
                Some(d) => ('-', d),
                None => ('+', exp),
            };
            format!("{mantissa}e{sign}{digits:0>2}")
        }
    }
}

/// C's `%.{p}g` (Python's `f"{x:.{p}g}"`), for messages.
pub fn fmt_g(x: f64, p: usize) -> String {
    if !x.is_finite() {
        return py_repr(x);
    }
    if x == 0.0 {
        return if x.is_sign_negative() { "-0" } else { "0" }.into();
    }
    let p = p.max(1);
    let e = format!("{:.*e}", p - 1, x);
    let (mantissa, exp) = e.split_once('e').expect("exponent");
    let exp: i32 = exp.parse().expect("exponent");
    let strip = |s: &str| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s.to_string()
        }
    };
    if exp < -4 || exp >= p as i32 {
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", strip(mantissa), exp.abs())
    } else {
        let decimals = (p as i32 - 1 - exp).max(0) as usize;
        strip(&format!("{x:.decimals$}"))
    }
}

/// Load a scenario and apply the command line's overrides.
pub fn load_scenario(path: &Path, cycles: Option<usize>, step: Option<f64>) -> Result<Scenario> {
    let mut sc = Scenario::load(path)?;
    if let Some(n) = cycles {
        sc.cycles = n;
    }
    if let Some(h) = step {
        sc.step_size = h;
    }
    Ok(sc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn py_repr_matches_python() {
        // repr() of the same floats in CPython 3.11.
        let cases = [
            (1e-5, "1e-05"),
            (1.5e-5, "1.5e-05"),
            (-2.5e-7, "-2.5e-07"),
            (1e16, "1e+16"),
            (1.2345e20, "1.2345e+20"),
            (1e-4, "0.0001"),
            (0.0001234, "0.0001234"),
            (123.0, "123.0"),
            (0.0, "0.0"),
            (-0.0, "-0.0"),
            (1e300, "1e+300"),
            (5e-324, "5e-324"),
            (9999999999999998.0, "9999999999999998.0"),
            (0.1 + 0.2, "0.30000000000000004"),
            (1.0, "1.0"),
            (f64::NAN, "nan"),
            (f64::NEG_INFINITY, "-inf"),
        ];
        for (x, want) in cases {
            assert_eq!(py_repr(x), want, "{x:?}");
        }
    }

    #[test]
    fn fmt_g_matches_c() {
        for (x, p, want) in [
            (74.123456, 4, "74.12"),
            (0.5, 9, "0.5"),
            (1e-5, 6, "1e-05"),
            (-500.0, 4, "-500"),
            (123456.0, 4, "1.235e+05"),
            (0.00012345, 3, "0.000123"),
            (9.99996, 4, "10"),
        ] {
            assert_eq!(fmt_g(x, p), want, "{x} {p}");
        }
    }

    #[test]
    fn steps_round_like_python() {
        assert_eq!(steps_per_cycle(1.0, 1e-5).unwrap(), 100_000);
        assert_eq!(steps_per_cycle(1.0, 5e-5).unwrap(), 20_000);
        assert!(steps_per_cycle(1.0, 3e-5).is_err());
        assert!(steps_per_cycle(1.0, 0.0).is_err());
    }

    #[test]
    fn variants_parse() {
        let v = Variant::parse("fine:cycles=2,step_size=5e-5").unwrap();
        assert_eq!(
            v,
            Variant {
                name: "fine".into(),
                cycles: 2,
                step_size: Some(5e-5),
                params: vec![],
            }
        );
        let v = Variant::parse("ext:cycles=1,K1_external=-400,plant.u=1,controller.learning=false")
            .unwrap();
        assert_eq!(
            v.params,
            vec![
                (
                    "controller".into(),
                    "K1_external".into(),
                    Value::Number(-400.0)
                ),
                ("plant".into(), "u".into(), Value::Number(1.0)),
                ("controller".into(), "learning".into(), Value::Bool(false)),
            ]
        );
        assert!(Variant::parse("x:cycles=1,other.p=1").is_err());
        assert_eq!(Variant::parse("a:3").unwrap().cycles, 3);
        assert!(Variant::parse("a").is_err());
        assert!(Variant::parse("a:cycles=0").is_err());
        assert!(Variant::parse("a b:1").is_err());
    }
}
