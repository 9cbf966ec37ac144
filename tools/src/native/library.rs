//! An FMU imported by the `fmi` crate 0.8: extracted, its modelDescription parsed and its
//! Co-Simulation binary loaded (`fmi::import::from_path`, `FmiImport::binding`). Instances are
//! made from it ([`FmuLib::instantiate`]) and driven through the raw binding in
//! [`super::imported`], because the crate's own `Instance` has no
//! fmi2SetRealInputDerivatives / fmi2GetRealOutputDerivatives.

use std::collections::HashMap;
use std::ffi::{c_void, CString};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use cosim::{Error, Result};
use fmi::fmi2::binding as b;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::schema::ScalarVariableElement;
use fmi::traits::FmiImport;
use fmi2_slave::VarType;

use super::imported::Imported;
use super::messages::{clear_messages, install_logger, messages};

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

/// The variables of a modelDescription with their index by name: what the FMI 2.0 import
/// ([`FmuLib`]) and the FMI 3.0 import ([`super::library3::Fmu3Lib`]) share.
#[derive(Clone, Debug)]
pub struct Variables {
    vars: Vec<Var>,
    by_name: HashMap<String, usize>,
}

impl Variables {
    /// `vars` in modelDescription order; a name given twice is refused.
    pub fn new(vars: Vec<Var>) -> std::result::Result<Variables, String> {
        let mut by_name = HashMap::with_capacity(vars.len());
        for (i, v) in vars.iter().enumerate() {
            if by_name.insert(v.name.clone(), i).is_some() {
                return Err(format!("two variables are named '{}'", v.name));
            }
        }
        Ok(Variables { vars, by_name })
    }

    pub fn all(&self) -> &[Var] {
        &self.vars
    }

    /// A variable by name; the error names `fmu` and lists its variables.
    pub fn get(&self, fmu: &str, name: &str) -> Result<&Var> {
        match self.by_name.get(name) {
            Some(&i) => Ok(&self.vars[i]),
            None => Err(format!(
                "{fmu}: no variable '{name}' (have: {})",
                self.vars
                    .iter()
                    .map(|v| v.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
            .into()),
        }
    }
}

/// An FMU file that is not there: the error says how to build it.
pub(crate) fn check_exists(path: &Path) -> Result<()> {
    if path.is_file() {
        return Ok(());
    }
    Err(format!(
        "{} does not exist: build it with `cargo run --release -p tools --bin fmu-pack -- build`",
        path.display()
    )
    .into())
}

/// What run.json says of a loaded FMU, for either FMI version.
pub trait Described {
    /// The .fmu file.
    fn path(&self) -> &Path;
    /// The FMI 2.0 guid or the FMI 3.0 instantiationToken.
    fn guid(&self) -> &str;
    fn generation_tool(&self) -> &str;
    /// The modelDescription's fmiVersion ("2.0", "3.0").
    fn fmi_version(&self) -> &str;
}

impl Described for FmuLib {
    fn path(&self) -> &Path {
        &self.path
    }
    fn guid(&self) -> &str {
        &self.guid
    }
    fn generation_tool(&self) -> &str {
        &self.generation_tool
    }
    fn fmi_version(&self) -> &str {
        "2.0"
    }
}

/// An FMU imported by the `fmi` crate with its binary loaded: what instances are made from.
pub struct FmuLib {
    /// The .fmu file.
    pub path: PathBuf,
    pub model_identifier: String,
    pub guid: String,
    pub generation_tool: String,
    pub can_get_and_set_fmu_state: bool,
    /// numberOfContinuousStates and numberOfEventIndicators when the FMU declares
    /// `<ModelExchange>` (with the same modelIdentifier as `<CoSimulation>`, so one binary
    /// serves both), None otherwise.
    pub model_exchange: Option<(usize, usize)>,
    /// Why Model Exchange is not available, when it is not.
    no_model_exchange: String,
    vars: Variables,
    resource_uri: CString,
    // Field order matters for Drop: the library is unloaded before the extracted directory
    // (owned by `import`) is removed.
    pub(crate) binding: b::Fmi2Binding,
    #[allow(dead_code)]
    import: Fmi2Import,
}

impl FmuLib {
    /// Extract and parse `path` and load its Co-Simulation binary.
    pub fn load(path: &Path) -> Result<FmuLib> {
        install_logger();
        check_exists(path)?;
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
        // One binary serves both interfaces here: an ME of another modelIdentifier is not used.
        let (model_exchange, no_model_exchange) = match md.model_exchange.as_ref() {
            None => (None, "the FMU does not declare <ModelExchange>".to_string()),
            Some(me) if me.model_identifier == model_identifier => (
                Some((md.num_states(), md.num_event_indicators())),
                String::new(),
            ),
            Some(me) => (
                None,
                format!(
                    "<ModelExchange modelIdentifier=\"{}\"> differs from <CoSimulation modelIdentifier=\"{}\">: \
                     this master loads one binary per FMU",
                    me.model_identifier, model_identifier
                ),
            ),
        };
        if model_exchange.is_some() {
            let me = [
                ("fmi2SetTime", binding.fmi2SetTime.is_ok()),
                (
                    "fmi2SetContinuousStates",
                    binding.fmi2SetContinuousStates.is_ok(),
                ),
                (
                    "fmi2GetContinuousStates",
                    binding.fmi2GetContinuousStates.is_ok(),
                ),
                ("fmi2GetDerivatives", binding.fmi2GetDerivatives.is_ok()),
                (
                    "fmi2GetEventIndicators",
                    binding.fmi2GetEventIndicators.is_ok(),
                ),
                ("fmi2EnterEventMode", binding.fmi2EnterEventMode.is_ok()),
                (
                    "fmi2NewDiscreteStates",
                    binding.fmi2NewDiscreteStates.is_ok(),
                ),
                (
                    "fmi2EnterContinuousTimeMode",
                    binding.fmi2EnterContinuousTimeMode.is_ok(),
                ),
                (
                    "fmi2CompletedIntegratorStep",
                    binding.fmi2CompletedIntegratorStep.is_ok(),
                ),
            ];
            let missing: Vec<&str> = me.iter().filter(|(_, ok)| !ok).map(|(n, _)| *n).collect();
            if !missing.is_empty() {
                return Err(format!(
                    "{}: declares <ModelExchange> but the binary does not export {}",
                    path.display(),
                    missing.join(", ")
                )
                .into());
            }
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
                // Enumerations are read and written with fmi2Get/SetInteger.
                ScalarVariableElement::Enumeration => (VarType::Integer, None),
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
        let vars = Variables::new(vars).map_err(|e| format!("{}: {e}", path.display()))?;
        let resource_uri = CString::new(import.canonical_resource_path_string())
            .map_err(|e| format!("resource location: {e}"))?;
        Ok(FmuLib {
            path: path.to_path_buf(),
            model_identifier,
            guid: md.guid.clone(),
            generation_tool: md.generation_tool.clone().unwrap_or_default(),
            can_get_and_set_fmu_state: cs.can_get_and_set_fmu_state.unwrap_or(false),
            model_exchange,
            no_model_exchange,
            vars,
            resource_uri,
            binding,
            import,
        })
    }

    pub fn variables(&self) -> &[Var] {
        self.vars.all()
    }

    /// A variable by name; the error lists the FMU's variables.
    pub fn var(&self, name: &str) -> Result<&Var> {
        self.vars.get(&self.model_identifier, name)
    }

    /// fmi2Instantiate a Co-Simulation instance named `name` (on this thread: it stays here).
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Imported<'_>> {
        self.instantiate_as(name, logging_on, b::fmi2Type_fmi2CoSimulation)
    }

    /// fmi2Instantiate a Model Exchange instance named `name`.
    pub fn instantiate_me(&self, name: &str, logging_on: bool) -> Result<Imported<'_>> {
        if self.model_exchange.is_none() {
            return Err(format!("{}: {}", self.path.display(), self.no_model_exchange).into());
        }
        self.instantiate_as(name, logging_on, b::fmi2Type_fmi2ModelExchange)
    }

    fn instantiate_as(
        &self,
        name: &str,
        logging_on: bool,
        fmu_type: b::fmi2Type,
    ) -> Result<Imported<'_>> {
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
                fmu_type,
                guid.as_ptr(),
                self.resource_uri.as_ptr(),
                &*callbacks,
                0,
                logging_on as b::fmi2Boolean,
            )
        };
        if c.is_null() {
            return Err(Error {
                fmu: name.to_string(),
                call: "fmi2Instantiate".into(),
                variables: vec![],
                status: Some(b::fmi2Status_fmi2Error),
                messages: messages(name),
            });
        }
        Ok(Imported {
            lib: self,
            name: name.to_string(),
            c,
            _callbacks: callbacks,
            stepping: false,
            states: Vec::new(),
            no_set_prior: true,
            _not_send: PhantomData,
        })
    }
}

extern "C" {
    fn calloc(nobj: usize, size: usize) -> *mut c_void;
    fn free(p: *mut c_void);
}
