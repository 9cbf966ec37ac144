//! Packaging: every FMU of the project, its modelDescription.xml generated from its variable
//! table, its binary and its documentation, zipped into `dist/<modelIdentifier>.fmu` (FMI 2.0)
//! and, for the FMUs with an FMI 3.0 binary ([`FMUS3`]), `dist/fmi3/<modelIdentifier>.fmu`.

pub mod bench;
pub mod campaign;
pub mod native;

use std::io::Write;
use std::path::{Path, PathBuf};

use fmi2_slave::{xml, Model, ModelInfo};

/// One FMU of the project: its description and the Cargo package that builds its binary.
pub struct Fmu {
    pub info: &'static ModelInfo,
    /// Its Model Exchange side (`None`: Co-Simulation only).
    pub model_exchange: Option<fmi2_slave::ModelExchange>,
    pub package: &'static str,
}

impl Fmu {
    /// Its modelDescription.xml, with the interfaces it declares.
    pub fn model_description(&self) -> String {
        xml::model_description_me(self.info, self.model_exchange.as_ref())
    }
}

/// The FMUs of the project.
pub const FMUS: &[Fmu] = &[
    Fmu {
        info: &fmu_plant::Plant::INFO,
        model_exchange: fmu_plant::Plant::MODEL_EXCHANGE,
        package: "em-actuator",
    },
    Fmu {
        info: &fmu_controller::Controller::INFO,
        model_exchange: fmu_controller::Controller::MODEL_EXCHANGE,
        package: "mes-controller",
    },
    Fmu {
        info: &fmu_counter::Counter::INFO,
        model_exchange: fmu_counter::Counter::MODEL_EXCHANGE,
        package: "cycle-counter",
    },
];

/// One FMU of the project as FMI 3.0 (Co-Simulation, and Model Exchange where FMI 2.0 has it): its description, its clocks, the Cargo
/// package that builds its FMI 3.0 binary and that binary's library name.
pub struct Fmu3 {
    pub info: &'static ModelInfo,
    pub clocks: &'static [fmi2_slave::Clock],
    /// Its Model Exchange side (`None`: Co-Simulation only), as in FMI 2.0.
    pub model_exchange: Option<fmi2_slave::ModelExchange>,
    pub package: &'static str,
    /// The cdylib's name (`lib<name>.so` in the target directory); inside the FMU the binary is
    /// `binaries/x86_64-linux/<modelIdentifier>.so`.
    pub library: &'static str,
    documentation: fn() -> String,
}

impl Fmu3 {
    /// Its FMI 3.0 modelDescription.xml.
    pub fn model_description(&self) -> String {
        fmi3_slave::xml::model_description(self.info, self.clocks, self.model_exchange.as_ref())
    }

    /// Its FMI 3.0 documentation/index.html.
    pub fn documentation(&self) -> String {
        (self.documentation)()
    }
}

/// The FMUs of the project with an FMI 3.0 binary.
pub const FMUS3: &[Fmu3] = &[
    Fmu3 {
        info: &fmu_plant::Plant::INFO,
        clocks: fmu_plant::Plant::CLOCKS,
        model_exchange: fmu_plant::Plant::MODEL_EXCHANGE,
        package: "em-actuator-fmi3",
        library: "em_actuator_fmi3",
        documentation: fmi3_slave::xml::documentation_html_of::<fmu_plant::Plant>,
    },
    Fmu3 {
        info: &fmu_controller::Controller::INFO,
        clocks: fmu_controller::Controller::CLOCKS,
        model_exchange: fmu_controller::Controller::MODEL_EXCHANGE,
        package: "mes-controller-fmi3",
        library: "mes_controller_fmi3",
        documentation: fmi3_slave::xml::documentation_html_of::<fmu_controller::Controller>,
    },
    Fmu3 {
        info: &fmu_counter::Counter::INFO,
        clocks: fmu_counter::Counter::CLOCKS,
        model_exchange: fmu_counter::Counter::MODEL_EXCHANGE,
        package: "cycle-counter-fmi3",
        library: "cycle_counter_fmi3",
        documentation: fmi3_slave::xml::documentation_html_of::<fmu_counter::Counter>,
    },
];

/// Where the committed FMI 3.0 modelDescription of an FMU lives.
pub fn committed_model_description3(root: &Path, info: &ModelInfo) -> PathBuf {
    root.join("modelDescription")
        .join("fmi3")
        .join(info.model_identifier)
        .join("modelDescription.xml")
}

/// Write `<out_dir>/<modelIdentifier>.fmu` of FMI 3.0 from a built binary.
pub fn package3(fmu: &Fmu3, library: &Path, out_dir: &Path) -> Result<PathBuf, String> {
    let binary =
        std::fs::read(library).map_err(|e| format!("reading {}: {e}", library.display()))?;
    let id = fmu.info.model_identifier;
    let entries = vec![
        (
            "modelDescription.xml".to_string(),
            fmu.model_description().into_bytes(),
        ),
        (format!("binaries/x86_64-linux/{id}.so"), binary),
        (
            "documentation/index.html".to_string(),
            fmu.documentation().into_bytes(),
        ),
    ];
    write_zip(id, entries, out_dir)
}

/// The true plant, its start state and the controller's settings of a scenario: what the
/// monolithic continuous-time reference runs (no FMI).
pub fn reference_setup(
    sc: &cosim::Scenario,
) -> Result<
    (
        fmu_plant::physics::Params,
        fmu_plant::physics::State,
        fmu_controller::Settings,
    ),
    String,
> {
    use fmu_plant::{params_from, physics::State, vr as pvr, Plant};
    let pv = cosim::scenario::apply(&Plant::INFO, &sc.plant)?;
    let cv = cosim::scenario::apply(&fmu_controller::Controller::INFO, &sc.controller)?;
    let params = params_from(&pv);
    params.validate()?;
    let x0 = pv.r(pvr::X_START);
    let i0 = params
        .holding_current(x0)
        .ok_or("no holding current at x_start")?;
    let start = State {
        x: x0,
        v: pv.r(pvr::V_START),
        i: i0,
    };
    let settings = fmu_controller::settings_from(&cv)?;
    Ok((params, start, settings))
}

/// The workspace root (this crate lives in `tools/`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tools/ has a parent")
        .to_path_buf()
}

/// Where the committed modelDescription of an FMU lives.
pub fn committed_model_description(root: &Path, info: &ModelInfo) -> PathBuf {
    root.join("modelDescription")
        .join(info.model_identifier)
        .join("modelDescription.xml")
}

/// The shared library that `cargo build` produces for an FMU.
pub fn built_library(target_dir: &Path, profile: &str, info: &ModelInfo) -> PathBuf {
    target_dir
        .join(profile)
        .join(format!("lib{}.so", info.model_identifier))
}

/// The FMU of the project with this description.
pub fn fmu_of(info: &ModelInfo) -> Option<&'static Fmu> {
    FMUS.iter()
        .find(|f| f.info.model_identifier == info.model_identifier)
}

/// Write `<out_dir>/<modelIdentifier>.fmu` from a built binary.
pub fn package(info: &ModelInfo, library: &Path, out_dir: &Path) -> Result<PathBuf, String> {
    let me = fmu_of(info).and_then(|f| f.model_exchange);
    let binary =
        std::fs::read(library).map_err(|e| format!("reading {}: {e}", library.display()))?;
    let entries: Vec<(String, Vec<u8>)> = vec![
        (
            "modelDescription.xml".into(),
            xml::model_description_me(info, me.as_ref()).into_bytes(),
        ),
        (
            format!("binaries/linux64/{}.so", info.model_identifier),
            binary,
        ),
        (
            "documentation/index.html".into(),
            xml::documentation_html_me(info, me.is_some()).into_bytes(),
        ),
    ];
    write_zip(info.model_identifier, entries, out_dir)
}

/// Zip `entries` into `<out_dir>/<id>.fmu` (binaries executable), replacing the file atomically.
fn write_zip(id: &str, entries: Vec<(String, Vec<u8>)>, out_dir: &Path) -> Result<PathBuf, String> {
    std::fs::create_dir_all(out_dir).map_err(|e| format!("creating {}: {e}", out_dir.display()))?;
    let path = out_dir.join(format!("{id}.fmu"));
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    // Every entry dated 1980-01-01 (the zip format's epoch): the same sources give the same
    // bytes. zip's default is the current time whenever its `time` feature is on, which the
    // `fmi` crate's zip 8 turns on.
    let deflate = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::DEFAULT);
    for (name, data) in entries {
        let options = if name.ends_with(".so") {
            deflate.unix_permissions(0o755)
        } else {
            deflate.unix_permissions(0o644)
        };
        zip.start_file(name.as_str(), options)
            .map_err(|e| format!("{}: {name}: {e}", path.display()))?;
        zip.write_all(&data)
            .map_err(|e| format!("{}: {name}: {e}", path.display()))?;
    }
    let bytes = zip
        .finish()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .into_inner();
    // Replace the file atomically (write aside, then rename): a reader that has the old FMU
    // open keeps reading the old file, and an unchanged FMU is not rewritten at all.
    if std::fs::read(&path).is_ok_and(|old| old == bytes) {
        return Ok(path);
    }
    let tmp = out_dir.join(format!(".{id}.fmu.{}.tmp", std::process::id()));
    std::fs::write(&tmp, &bytes).map_err(|e| format!("writing {}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, &path)
        .map_err(|e| format!("renaming {} to {}: {e}", tmp.display(), path.display()))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same entries give the same archive whenever it is written: every entry is dated
    /// 1980-01-01, not with the time of writing (zip's default once its `time` feature is on).
    #[test]
    fn an_fmu_archive_does_not_depend_on_when_it_is_written() {
        let dir = std::env::temp_dir().join(format!("write_zip_test_{}", std::process::id()));
        let entries = || {
            vec![
                ("modelDescription.xml".to_string(), b"<x/>".to_vec()),
                ("binaries/x86_64-linux/m.so".to_string(), vec![0u8; 64]),
            ]
        };
        let path = write_zip("m", entries(), &dir).unwrap();
        let first = std::fs::read(&path).unwrap();
        let mut archive = zip::ZipArchive::new(std::io::Cursor::new(first.clone())).unwrap();
        for k in 0..archive.len() {
            let entry = archive.by_index(k).unwrap();
            assert_eq!(
                entry.last_modified(),
                Some(zip::DateTime::DEFAULT),
                "{}",
                entry.name()
            );
            let executable = entry.name().ends_with(".so");
            assert_eq!(
                entry.unix_mode().map(|m| m & 0o777),
                Some(if executable { 0o755 } else { 0o644 })
            );
        }
        std::fs::remove_file(&path).unwrap();
        let again = write_zip("m", entries(), &dir).unwrap();
        assert_eq!(std::fs::read(&again).unwrap(), first);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
