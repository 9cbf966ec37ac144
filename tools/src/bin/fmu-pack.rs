//! fmu-pack: build and package the project's FMUs.
//!
//!   fmu-pack build [--debug]            cargo-build every FMU binary, write dist/<id>.fmu (FMI 2.0)
//!                                       and dist/fmi3/<id>.fmu (FMI 3.0, the FMUs of FMUS3)
//!   fmu-pack model-descriptions         regenerate modelDescription/<id>/modelDescription.xml and
//!                                       modelDescription/fmi3/<id>/modelDescription.xml
//!   fmu-pack check-model-descriptions   fail if a committed modelDescription.xml is stale

use std::path::PathBuf;
use std::process::{Command, ExitCode};

use tools::{
    built_library, committed_model_description, committed_model_description3, package, package3,
    workspace_root, FMUS, FMUS3,
};

fn build(debug: bool) -> Result<(), String> {
    let root = workspace_root();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.current_dir(&root).arg("build");
    if !debug {
        cmd.arg("--release");
    }
    // The whole workspace, not only the FMU packages: cargo resolves the features of shared
    // dependencies per selection of packages, and the FMUs alone select fewer of them (typenum's
    // `const-generics`, through the importer's crates), which made every later `cargo build` or
    // `cargo test --workspace` compile nalgebra, the plant and the controller a second time.
    cmd.arg("--workspace");
    let status = cmd.status().map_err(|e| format!("running cargo: {e}"))?;
    if !status.success() {
        return Err(format!("cargo build of the FMU binaries failed ({status})"));
    }
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"));
    let dist = root.join("dist");
    for fmu in FMUS {
        let lib = built_library(&target, if debug { "debug" } else { "release" }, fmu.info);
        let path = package(fmu.info, &lib, &dist)?;
        println!("wrote {}", path.display());
    }
    let dist3 = dist.join("fmi3");
    for fmu in FMUS3 {
        let lib = target
            .join(if debug { "debug" } else { "release" })
            .join(format!("lib{}.so", fmu.library));
        let path = package3(fmu, &lib, &dist3)?;
        println!("wrote {}", path.display());
    }
    check_model_descriptions()
}

/// Every committed modelDescription.xml and what the tables generate: FMI 2.0, then FMI 3.0.
fn model_descriptions() -> Vec<(PathBuf, String, &'static str)> {
    let root = workspace_root();
    let fmi2 = FMUS.iter().map(|f| {
        (
            committed_model_description(&root, f.info),
            f.model_description(),
            f.info.model_identifier,
        )
    });
    let fmi3 = FMUS3.iter().map(|f| {
        (
            committed_model_description3(&root, f.info),
            f.model_description(),
            f.info.model_identifier,
        )
    });
    fmi2.chain(fmi3).collect()
}

fn write_model_descriptions() -> Result<(), String> {
    for (path, text, _) in model_descriptions() {
        std::fs::create_dir_all(path.parent().unwrap()).map_err(|e| e.to_string())?;
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn check_model_descriptions() -> Result<(), String> {
    for (path, text, id) in model_descriptions() {
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        if committed != text {
            return Err(format!(
                "{} differs from the variable table of {}: run `cargo run -p tools --bin fmu-pack -- model-descriptions` and commit it",
                path.display(),
                id
            ));
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("build") => build(args.iter().any(|a| a == "--debug")),
        Some("model-descriptions") => write_model_descriptions(),
        Some("check-model-descriptions") => check_model_descriptions(),
        _ => Err(
            "usage: fmu-pack build [--debug] | model-descriptions | check-model-descriptions"
                .into(),
        ),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmu-pack: {e}");
            ExitCode::FAILURE
        }
    }
}
