//! The output files of a run, as the fmpy master writes them: trace.csv, cycles.csv (the rows
//! and their formatting are `cosim::records`'), and run.json with the scenario, the FMUs and
//! the timing.

use std::path::Path;

use cosim::records::{write_cycles, write_trace};
use cosim::{Error, Result};
use serde_json::json;

use super::library::Described;
use super::run::RunOutput;

/// Where an FMU came from, for run.json.
#[derive(Clone, Debug)]
pub struct FmuInfo {
    /// (name, path relative to the workspace, guid or instantiationToken, generationTool)
    pub entries: Vec<(String, String, String, String)>,
    /// The FMUs' fmiVersion when it is FMI 3.0 (run.json then says so, as the fmpy master's
    /// does; an FMI 2.0 run.json keeps its fields).
    pub fmi3_version: Option<String>,
}

impl FmuInfo {
    pub fn of(plant: &impl Described, controller: &impl Described) -> FmuInfo {
        let root = crate::workspace_root();
        let rel = |p: &Path| {
            let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
            abs.strip_prefix(&root)
                .map(|r| r.display().to_string())
                .unwrap_or_else(|_| abs.display().to_string())
        };
        let entry = |n: &str, l: &dyn Described| {
            (
                n.to_string(),
                rel(l.path()),
                l.guid().to_string(),
                l.generation_tool().to_string(),
            )
        };
        FmuInfo {
            entries: vec![entry("plant", plant), entry("controller", controller)],
            fmi3_version: Some(plant.fmi_version())
                .filter(|v| v.starts_with("3."))
                .map(str::to_string),
        }
    }
}

/// trace.csv, cycles.csv and run.json in `out`.
pub fn write(out: &Path, result: &RunOutput, fmus: Option<&FmuInfo>) -> Result<()> {
    std::fs::create_dir_all(out).map_err(|e| Error::master(format!("{}: {e}", out.display())))?;
    write_trace(&out.join("trace.csv"), &result.trace)?;
    write_cycles(&out.join("cycles.csv"), &result.cycles)?;
    let mut fm = serde_json::Map::new();
    let fmi3 = fmus.and_then(|i| i.fmi3_version.as_deref());
    if let Some(info) = fmus {
        for (name, path, guid, tool) in &info.entries {
            let mut e = json!({"path": path, "guid": guid, "generationTool": tool});
            if let Some(version) = fmi3 {
                e["fmiVersion"] = json!(version);
            }
            fm.insert(name.clone(), e);
        }
    }
    let mut info = json!({
        "scenario": result.scenario,
        "interface": if result.model_exchange.is_some() { "ModelExchange" } else { "CoSimulation" },
        "timing": result.timing,
        "fmus": fm,
        "master": "native (tools/src/native)",
    });
    if fmi3.is_some() {
        info["fmi"] = json!(3);
    }
    if let Some(me) = &result.model_exchange {
        info["model_exchange"] = json!(me);
    }
    let path = out.join("run.json");
    let text = serde_json::to_string_pretty(&info).map_err(|e| e.to_string())? + "\n";
    std::fs::write(&path, text).map_err(|e| Error::master(format!("{}: {e}", path.display())))
}
