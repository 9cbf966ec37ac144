//! An FMI 3.0 Co-Simulation FMU imported by the native master: the archive extracted (the
//! `zip` crate), its modelDescription read ([`super::md3`]) and its binary loaded through the
//! raw FMI 3.0 bindings of `fmi-sys` (libloading). Instances are made from it
//! ([`Fmu3Lib::instantiate`]) and driven in [`super::imported3`]. The `fmi` crate's own FMI
//! 3.0 import is not used: its fmi-schema 0.8 refuses our modelDescriptions (docs/fmi3.md).

use std::ffi::CString;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use cosim::{Error, Result};
use fmi_sys::fmi3 as b;

use super::imported3::{log_message, Imported3, InstanceEnvironment};
use super::library::{check_exists, Described, Var, Variables};
use super::md3::{self, Clock, Description};
use super::messages::{clear_messages, messages};

/// The log categories through which an FMU reports its non-OK statuses (FMI 3.0 `2_4`,
/// *Definition of Log Categories*): enabled so that every error quotes the FMU's reason, as the
/// FMI 2.0 path does and as `em_mes.fmu.Fmu3` does.
pub const STATUS_CATEGORIES: [&str; 4] = [
    "logStatusWarning",
    "logStatusDiscard",
    "logStatusError",
    "logStatusFatal",
];

/// The FMI 3.0 functions the native master calls: their absence refuses the FMU at load.
const NEEDED: [&str; 18] = [
    "fmi3InstantiateCoSimulation",
    "fmi3FreeInstance",
    "fmi3SetDebugLogging",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3EnterEventMode",
    "fmi3UpdateDiscreteStates",
    "fmi3EnterStepMode",
    "fmi3SetClock",
    "fmi3GetClock",
    "fmi3Terminate",
    "fmi3GetFloat64",
    "fmi3SetFloat64",
    "fmi3GetInt32",
    "fmi3SetInt32",
    "fmi3GetBoolean",
    "fmi3SetBoolean",
    "fmi3DoStep",
];

/// The platform directory of `binaries/` for this build (FMI 3.0 `2_5_fmu_distribution.adoc`).
fn platform() -> (String, &'static str) {
    let os = match std::env::consts::OS {
        "macos" => "darwin",
        other => other,
    };
    let ext = match os {
        "windows" => "dll",
        "darwin" => "dylib",
        _ => "so",
    };
    (format!("{}-{os}", std::env::consts::ARCH), ext)
}

/// The directory an FMU was extracted to, removed when dropped.
struct Extracted(PathBuf);

impl Extracted {
    fn new(archive: &mut zip::ZipArchive<File>, fmu: &Path) -> Result<Extracted> {
        static COUNT: AtomicU64 = AtomicU64::new(0);
        let dir = std::env::temp_dir().join(format!(
            "native-master-fmi3-{}-{}",
            std::process::id(),
            COUNT.fetch_add(1, Ordering::Relaxed)
        ));
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let extracted = Extracted(dir);
        archive.extract(&extracted.0).map_err(|e| {
            format!(
                "{}: extracting to {}: {e}",
                fmu.display(),
                extracted.0.display()
            )
        })?;
        Ok(extracted)
    }
}

impl Drop for Extracted {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The modelDescription.xml of an .fmu, as text.
fn read_model_description(archive: &mut zip::ZipArchive<File>, fmu: &Path) -> Result<String> {
    let mut entry = archive.by_name("modelDescription.xml").map_err(|e| {
        format!(
            "{}: no modelDescription.xml in the archive ({e})",
            fmu.display()
        )
    })?;
    let mut xml = String::new();
    entry
        .read_to_string(&mut xml)
        .map_err(|e| format!("{}: reading modelDescription.xml: {e}", fmu.display()))?;
    Ok(xml)
}

fn open(path: &Path) -> Result<zip::ZipArchive<File>> {
    check_exists(path)?;
    let file = File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    zip::ZipArchive::new(file)
        .map_err(|e| Error::master(format!("{}: not an FMU archive: {e}", path.display())))
}

/// The major FMI version of an .fmu (2 or 3), from its modelDescription's `fmiVersion`: so
/// that an FMU of the other version is refused by path before it is loaded.
pub fn fmi_version(path: &Path) -> Result<u32> {
    let mut archive = open(path)?;
    let xml = read_model_description(&mut archive, path)?;
    let version = xmlparser::Tokenizer::from(xml.as_str())
        .map_while(|t| t.ok())
        .find_map(|t| match t {
            xmlparser::Token::Attribute { local, value, .. } if local.as_str() == "fmiVersion" => {
                Some(value.as_str().to_string())
            }
            _ => None,
        })
        .ok_or_else(|| format!("{}: the modelDescription has no fmiVersion", path.display()))?;
    version
        .split('.')
        .next()
        .and_then(|m| m.parse().ok())
        .ok_or_else(|| format!("{}: fmiVersion \"{version}\"", path.display()).into())
}

/// An FMI 3.0 FMU with its binary loaded: what instances are made from.
pub struct Fmu3Lib {
    /// The .fmu file.
    pub path: PathBuf,
    pub description: Description,
    vars: Variables,
    /// The extracted `resources/` with a trailing separator, None when the FMU has none
    /// (`resourcePath` is then NULL, `2_3_common_states.adoc:79-86`).
    resource_path: Option<CString>,
    /// The LogCategories of [`STATUS_CATEGORIES`] the FMU declares.
    pub(crate) status_categories: Vec<CString>,
    // Field order matters for Drop: the library is unloaded before the extracted directory
    // is removed.
    pub(crate) binding: b::Fmi3Binding,
    _dir: Extracted,
}

impl Described for Fmu3Lib {
    fn path(&self) -> &Path {
        &self.path
    }
    fn guid(&self) -> &str {
        &self.description.instantiation_token
    }
    fn generation_tool(&self) -> &str {
        &self.description.generation_tool
    }
    fn fmi_version(&self) -> &str {
        &self.description.fmi_version
    }
}

impl Fmu3Lib {
    /// Extract and read `path` and load its Co-Simulation binary.
    pub fn load(path: &Path) -> Result<Fmu3Lib> {
        let mut archive = open(path)?;
        let xml = read_model_description(&mut archive, path)?;
        let description = md3::parse(&xml, &path.display().to_string())?;
        let vars = Variables::new(description.variables.clone())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        if !description.clocks.is_empty() && !description.has_event_mode {
            return Err(format!(
                "{}: the FMU has clocks ({}) but <CoSimulation> does not declare hasEventMode = true, \
                 which they need (2_3_common_states.adoc:90)",
                path.display(),
                clock_names(&description.clocks)
            )
            .into());
        }
        let dir = Extracted::new(&mut archive, path)?;
        let (platform, ext) = platform();
        let id = &description.model_identifier;
        let binary = dir
            .0
            .join("binaries")
            .join(&platform)
            .join(format!("{id}.{ext}"));
        if !binary.is_file() {
            return Err(format!(
                "{}: no binaries/{platform}/{id}.{ext} in the archive (<CoSimulation modelIdentifier=\"{id}\">)",
                path.display()
            )
            .into());
        }
        // SAFETY: loading the FMU's library runs its initializers; that is what importing an
        // FMU means. Every symbol is checked below before it is called.
        let binding = unsafe { b::Fmi3Binding::new(&binary) }
            .map_err(|e| format!("{}: loading {}: {e}", path.display(), binary.display()))?;
        let missing = missing_functions(&binding);
        if !missing.is_empty() {
            return Err(format!(
                "{}: the binary does not export {}",
                path.display(),
                missing.join(", ")
            )
            .into());
        }
        let resources = dir.0.join("resources");
        let resource_path = if resources.is_dir() {
            let mut s = resources.display().to_string();
            s.push(std::path::MAIN_SEPARATOR);
            Some(CString::new(s).map_err(|e| format!("resource path: {e}"))?)
        } else {
            None
        };
        let status_categories = STATUS_CATEGORIES
            .iter()
            .filter(|c| description.log_categories.iter().any(|d| d == *c))
            .map(|c| CString::new(*c).expect("no NUL in a category name"))
            .collect();
        Ok(Fmu3Lib {
            path: path.to_path_buf(),
            description,
            vars,
            resource_path,
            status_categories,
            binding,
            _dir: dir,
        })
    }

    pub fn model_identifier(&self) -> &str {
        &self.description.model_identifier
    }

    pub fn variables(&self) -> &[Var] {
        self.vars.all()
    }

    /// A variable by name; the error lists the FMU's variables.
    pub fn var(&self, name: &str) -> Result<&Var> {
        self.vars.get(self.model_identifier(), name)
    }

    pub fn clocks(&self) -> &[Clock] {
        &self.description.clocks
    }

    /// eventModeUsed at instantiation: exactly when the FMU has clocks, for which the standard
    /// requires it (`2_3_common_states.adoc:90`); as `em_mes.fmu.Fmu3`.
    pub fn event_mode_used(&self) -> bool {
        !self.description.clocks.is_empty()
    }

    /// The functions Model Exchange calls beyond those every instance needs ([`NEEDED`]).
    fn missing_me_functions(&self) -> Vec<&'static str> {
        let b = &self.binding;
        [
            (
                "fmi3InstantiateModelExchange",
                b.fmi3InstantiateModelExchange.is_ok(),
            ),
            ("fmi3SetTime", b.fmi3SetTime.is_ok()),
            ("fmi3SetContinuousStates", b.fmi3SetContinuousStates.is_ok()),
            ("fmi3GetContinuousStates", b.fmi3GetContinuousStates.is_ok()),
            (
                "fmi3GetContinuousStateDerivatives",
                b.fmi3GetContinuousStateDerivatives.is_ok(),
            ),
            ("fmi3GetEventIndicators", b.fmi3GetEventIndicators.is_ok()),
            (
                "fmi3EnterContinuousTimeMode",
                b.fmi3EnterContinuousTimeMode.is_ok(),
            ),
            (
                "fmi3CompletedIntegratorStep",
                b.fmi3CompletedIntegratorStep.is_ok(),
            ),
        ]
        .into_iter()
        .filter(|(_, ok)| !ok)
        .map(|(n, _)| n)
        .collect()
    }

    /// Model Exchange: (the number of continuous states, of event indicators), `None` if the FMU
    /// does not declare `<ModelExchange>`.
    pub fn model_exchange(&self) -> Option<(usize, usize)> {
        let d = &self.description;
        d.model_exchange
            .as_ref()
            .map(|_| (d.continuous_states, d.event_indicators))
    }

    /// fmi3InstantiateModelExchange an instance named `name` (as [`Fmu3Lib::instantiate`]:
    /// this thread, the logging). Refused if the FMU declares no `<ModelExchange>` (or another
    /// modelIdentifier than its Co-Simulation's binary) or its binary lacks a Model Exchange
    /// function.
    pub fn instantiate_me(&self, name: &str, logging_on: bool) -> Result<Imported3<'_>> {
        let d = &self.description;
        match d.model_exchange.as_deref() {
            None => {
                return Err(format!(
                    "{}: the FMU declares no <ModelExchange>: it runs as Co-Simulation only",
                    self.path.display()
                )
                .into())
            }
            Some(id) if id != d.model_identifier => {
                return Err(format!(
                    "{}: <ModelExchange modelIdentifier=\"{id}\"> is not the Co-Simulation binary's \"{}\": \
                     this master loads one binary",
                    self.path.display(),
                    d.model_identifier
                )
                .into())
            }
            Some(_) => {}
        }
        let missing = self.missing_me_functions();
        if !missing.is_empty() {
            return Err(format!(
                "{}: the binary does not export {}, which Model Exchange calls",
                self.path.display(),
                missing.join(", ")
            )
            .into());
        }
        self.instantiate_with(name, logging_on, true)
    }

    /// fmi3InstantiateCoSimulation an instance named `name` (on this thread: it stays here).
    /// With `logging_on` every category is enabled; otherwise loggingOn is still true but only
    /// the status categories are (fmi3SetDebugLogging), so that errors quote the FMU's reason.
    pub fn instantiate(&self, name: &str, logging_on: bool) -> Result<Imported3<'_>> {
        self.instantiate_with(name, logging_on, false)
    }

    /// fmi3InstantiateCoSimulation, or fmi3InstantiateModelExchange if `me`.
    fn instantiate_with(&self, name: &str, logging_on: bool, me: bool) -> Result<Imported3<'_>> {
        clear_messages(name);
        let cname = CString::new(name).map_err(|e| format!("instance name: {e}"))?;
        let token = CString::new(self.description.instantiation_token.as_str())
            .map_err(|e| format!("instantiationToken: {e}"))?;
        let env = Box::new(InstanceEnvironment {
            name: name.to_string(),
        });
        let status_only = !logging_on && !self.status_categories.is_empty();
        // SAFETY: the strings outlive the call; the environment is boxed and kept with the
        // instance, so its address stays valid for every callback until fmi3FreeInstance.
        let resource_path = self
            .resource_path
            .as_ref()
            .map_or(std::ptr::null(), |p| p.as_ptr());
        let environment = &*env as *const InstanceEnvironment as b::fmi3InstanceEnvironment;
        let c = unsafe {
            if me {
                self.binding.fmi3InstantiateModelExchange(
                    cname.as_ptr(),
                    token.as_ptr(),
                    resource_path,
                    false,
                    logging_on || status_only,
                    environment,
                    Some(log_message),
                )
            } else {
                self.binding.fmi3InstantiateCoSimulation(
                    cname.as_ptr(),
                    token.as_ptr(),
                    resource_path,
                    false,
                    logging_on || status_only,
                    self.event_mode_used(),
                    false,
                    std::ptr::null(),
                    0,
                    environment,
                    Some(log_message),
                    None,
                )
            }
        };
        let function = if me {
            "fmi3InstantiateModelExchange"
        } else {
            "fmi3InstantiateCoSimulation"
        };
        if c.is_null() {
            let log = messages(name);
            return Err(Error {
                fmu: name.to_string(),
                call: format!(
                    "{name}: {function} returned NULL: {}",
                    if log.is_empty() {
                        "no message logged".to_string()
                    } else {
                        log.join("; ")
                    }
                ),
                variables: vec![],
                status: None,
                messages: log,
            });
        }
        let instance = Imported3::new(self, name, c, env, me);
        if status_only {
            let names: Vec<b::fmi3String> =
                self.status_categories.iter().map(|c| c.as_ptr()).collect();
            instance.call(
                // SAFETY: the instance is live, the names outlive the call.
                unsafe {
                    self.binding
                        .fmi3SetDebugLogging(c, true, names.len(), names.as_ptr())
                },
                "fmi3SetDebugLogging",
                &[],
            )?;
        }
        Ok(instance)
    }
}

fn clock_names(clocks: &[Clock]) -> String {
    clocks
        .iter()
        .map(|c| c.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn missing_functions(binding: &b::Fmi3Binding) -> Vec<&'static str> {
    let present = [
        binding.fmi3InstantiateCoSimulation.is_ok(),
        binding.fmi3FreeInstance.is_ok(),
        binding.fmi3SetDebugLogging.is_ok(),
        binding.fmi3EnterInitializationMode.is_ok(),
        binding.fmi3ExitInitializationMode.is_ok(),
        binding.fmi3EnterEventMode.is_ok(),
        binding.fmi3UpdateDiscreteStates.is_ok(),
        binding.fmi3EnterStepMode.is_ok(),
        binding.fmi3SetClock.is_ok(),
        binding.fmi3GetClock.is_ok(),
        binding.fmi3Terminate.is_ok(),
        binding.fmi3GetFloat64.is_ok(),
        binding.fmi3SetFloat64.is_ok(),
        binding.fmi3GetInt32.is_ok(),
        binding.fmi3SetInt32.is_ok(),
        binding.fmi3GetBoolean.is_ok(),
        binding.fmi3SetBoolean.is_ok(),
        binding.fmi3DoStep.is_ok(),
    ];
    NEEDED
        .iter()
        .zip(present)
        .filter(|(_, ok)| !ok)
        .map(|(n, _)| *n)
        .collect()
}
