//! Scenario files: one JSON file drives the fmpy master, the native master
//! and the monolithic reference. Parameters are given by FMU variable name.

use std::collections::BTreeMap;
use std::path::Path;

use fmi2_slave::{ModelInfo, Start, Values};
use serde::{Deserialize, Serialize};

/// A parameter value as JSON gives it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Value {
    Bool(bool),
    Number(f64),
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default = "default_name")]
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default = "default_step")]
    pub step_size: f64,
    #[serde(default = "default_cycles")]
    pub cycles: usize,
    #[serde(default)]
    pub plant: BTreeMap<String, Value>,
    #[serde(default)]
    pub controller: BTreeMap<String, Value>,
    #[serde(default = "default_record_every")]
    pub record_every: usize,
    #[serde(default)]
    pub record_cycles: Vec<usize>,
    /// How the master passes the signals: "derivatives" (default), "held" or "jacobi".
    #[serde(default)]
    pub exchange: crate::Exchange,
}

fn default_name() -> String {
    "default".into()
}
fn default_step() -> f64 {
    1e-5
}
fn default_cycles() -> usize {
    1
}
fn default_record_every() -> usize {
    10
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Load and apply a command line's overrides of the cycles and the step.
    pub fn load_with(
        path: &Path,
        cycles: Option<usize>,
        step: Option<f64>,
    ) -> Result<Scenario, String> {
        let mut sc = Scenario::load(path)?;
        if let Some(n) = cycles {
            sc.cycles = n;
        }
        if let Some(h) = step {
            sc.step_size = h;
        }
        Ok(sc)
    }

    /// The plant's parameters as (name, value), in name order.
    pub fn plant_parameters(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.plant.iter().map(|(k, v)| (k.as_str(), v))
    }

    /// The controller's parameters as (name, value), in name order.
    pub fn controller_parameters(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.controller.iter().map(|(k, v)| (k.as_str(), v))
    }
}

/// The values of an FMU's variables with the scenario's parameters applied by name.
pub fn apply(info: &ModelInfo, params: &BTreeMap<String, Value>) -> Result<Values, String> {
    let mut values = Values::from_start(info.variables);
    for (name, value) in params {
        let var = info
            .by_name(name)
            .ok_or_else(|| format!("{}: no variable '{name}'", info.model_identifier))?;
        let i = var.vr as usize;
        match (var.start, value) {
            (Some(Start::Real(_)), Value::Number(x)) => values.real[i] = *x,
            (Some(Start::Integer(_)), Value::Number(x)) if x.fract() == 0.0 => {
                values.integer[i] = *x as i32
            }
            (Some(Start::Boolean(_)), Value::Bool(b)) => values.boolean[i] = *b,
            (Some(Start::Boolean(_)), Value::Number(x)) => values.boolean[i] = *x != 0.0,
            _ => {
                return Err(format!(
                    "{}: '{name}' cannot be set to {value:?}",
                    info.model_identifier
                ))
            }
        }
    }
    Ok(values)
}
