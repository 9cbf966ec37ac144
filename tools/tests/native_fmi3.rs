//! The native master on the FMI 3.0 Co-Simulation FMUs (`native-master run --fmi 3`,
//! `tools::native::{library3, imported3}`): the paper's scenario, a few cycles, gives the FMI
//! 2.0 run's cycles.csv and trace.csv byte for byte with the same held coupling, through the
//! plant's Int32 `cycle` and through its clock `cycle_reset`; what FMI 3.0 cannot run is
//! refused by name; the FMUs' errors name the instance, the call, the variable and quote the
//! FMU's reason. (The 40-cycle run and the comparison with the fmpy master: docs/fmi3.md and
//! tests/test_fmi3.py.)
//!
//! The plant and controller FMUs of both versions are those in dist/ that `tools/setup.sh`
//! (`fmu-pack build`) wrote; one that is missing or older than its library in target/release is
//! packaged again from that library as `fmu-pack build` does (`tools::package`,
//! `tools::package3`). This test does not call cargo: building four FMU packages here resolves
//! the features of their dependencies otherwise than the workspace build does, and recompiled
//! the plant and the controller (20 s measured), which is why `fmu-pack build` builds the whole
//! workspace. After changing an FMU, run `cargo run --release -p tools --bin fmu-pack -- build`
//! (or `tools/setup.sh`) before this test.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::SystemTime;

use cosim::{Coupling, Scenario, Slave};
use tools::native::{self, Fmu3Lib, Options};

fn mtime(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// The FMI 2.0 and FMI 3.0 plant and controller FMUs in dist/, none older than its library.
fn fmus() -> &'static () {
    static DONE: OnceLock<()> = OnceLock::new();
    DONE.get_or_init(|| {
        let root = tools::workspace_root();
        let target = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target"));
        let scratch = target.join("native_fmi3_test");
        let up_to_date = |fmu: PathBuf, lib: PathBuf, package: &dyn Fn(&Path) -> PathBuf| {
            let stale = match (mtime(&fmu), mtime(&lib)) {
                (None, None) => panic!(
                    "{} and {} are missing: run `bash tools/setup.sh` (or `cargo run --release -p \
                     tools --bin fmu-pack -- build`)",
                    fmu.display(),
                    lib.display()
                ),
                (None, _) => true,
                (Some(f), Some(l)) => f < l,
                (Some(_), None) => false,
            };
            if stale {
                eprintln!(
                    "{} is missing or older than {}: packaging it",
                    fmu.display(),
                    lib.display()
                );
                // Written beside and renamed into dist/, so a concurrent reader never sees a
                // partial zip.
                let written = package(&lib);
                std::fs::create_dir_all(fmu.parent().unwrap()).unwrap();
                std::fs::rename(&written, &fmu).unwrap();
            }
        };
        for f in &tools::FMUS[..2] {
            up_to_date(
                root.join("dist")
                    .join(format!("{}.fmu", f.info.model_identifier)),
                tools::built_library(&target, "release", f.info),
                &|lib| tools::package(f.info, lib, &scratch.join("2")).unwrap(),
            );
        }
        for f in &tools::FMUS3[..2] {
            up_to_date(
                root.join("dist/fmi3")
                    .join(format!("{}.fmu", f.info.model_identifier)),
                target.join("release").join(format!("lib{}.so", f.library)),
                &|lib| tools::package3(f, lib, &scratch.join("3")).unwrap(),
            );
        }
    })
}

/// scenarios/paper.json with a held coupling over `cycles` cycles, a trace of every 20th step
/// of the first and last cycle.
fn paper(coupling: Coupling, cycles: usize) -> Scenario {
    let root = tools::workspace_root();
    let mut sc = Scenario::load(&root.join("scenarios/paper.json")).unwrap();
    sc.coupling = coupling;
    sc.cycles = cycles;
    sc.record_every = 20;
    sc.record_cycles = vec![1, cycles];
    sc
}

fn quiet(fmi: u32, plant_clock: bool) -> Options {
    Options {
        progress: false,
        fmi,
        plant_clock,
        ..Options::default()
    }
}

/// One run through `native::run` (what `native-master run` does) with its files written to
/// `dir`: (cycles.csv, trace.csv, run.json).
fn files(sc: &Scenario, opts: &Options, dir: &Path) -> (Vec<u8>, Vec<u8>, serde_json::Value) {
    fmus();
    let (p, c) = native::default_fmus_of(opts.fmi);
    let (out, info) = native::run(sc, &p, &c, opts).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.cycles.len(), sc.cycles);
    native::write(dir, &out, Some(&info)).unwrap();
    let read = |f: &str| std::fs::read(dir.join(f)).unwrap();
    let json = serde_json::from_slice(&read("run.json")).unwrap();
    (read("cycles.csv"), read("trace.csv"), json)
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("native_fmi3-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn the_paper_scenario_through_fmi3_gives_the_fmi2_files_byte_for_byte() {
    let dir = scratch("paper");
    let sc = paper(Coupling::Held, 3);
    let (c2, t2, j2) = files(&sc, &quiet(2, false), &dir.join("fmi2"));
    let (c3, t3, j3) = files(&sc, &quiet(3, false), &dir.join("fmi3"));
    let (cc, tc, jc) = files(&sc, &quiet(3, true), &dir.join("clock"));
    assert!(
        c3 == c2,
        "cycles.csv FMI 3.0 (Int32 cycle) differs from FMI 2.0"
    );
    assert!(
        t3 == t2,
        "trace.csv FMI 3.0 (Int32 cycle) differs from FMI 2.0"
    );
    assert!(
        cc == c2,
        "cycles.csv FMI 3.0 (clock cycle_reset) differs from FMI 2.0"
    );
    assert!(
        tc == t2,
        "trace.csv FMI 3.0 (clock cycle_reset) differs from FMI 2.0"
    );
    // The comparison can fail: the learner moved the gains and lowered the cost by cycle 3,
    // the trace has both recorded cycles, and the other held coupling gives other rows.
    let rows: Vec<Vec<f64>> = String::from_utf8(c3.clone())
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3);
    assert!(
        rows[2][2] != rows[0][2] && rows[2][1] < rows[0][1],
        "{rows:?}"
    );
    assert!(String::from_utf8(t3).unwrap().lines().count() > 100);
    let jacobi = paper(Coupling::Jacobi, 2);
    let (cj2, _, _) = files(&jacobi, &quiet(2, false), &dir.join("j2"));
    let (cj3, _, _) = files(&jacobi, &quiet(3, true), &dir.join("j3"));
    assert!(cj3 == cj2, "jacobi: FMI 3.0 differs from FMI 2.0");
    assert_ne!(&cj3[..], &c3[..cj3.len().min(c3.len())]);
    // run.json: FMI 3.0 says so (as the fmpy master's does); FMI 2.0 keeps its fields.
    assert_eq!(j3["fmi"], 3);
    assert_eq!(j3["timing"]["fmi"], 3);
    assert_eq!(j3["timing"]["plant_cycle"], "Int32 cycle");
    assert_eq!(jc["timing"]["plant_cycle"], "clock cycle_reset");
    assert_eq!(j3["fmus"]["plant"]["fmiVersion"], "3.0");
    assert_eq!(j3["fmus"]["plant"]["path"], "dist/fmi3/em_actuator.fmu");
    assert_eq!(j3["scenario"]["coupling"], "held");
    assert!(j2.get("fmi").is_none() && j2["timing"].get("fmi").is_none());
    assert!(j2["fmus"]["plant"].get("fmiVersion").is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_clock_path_gives_the_fmi2_files_byte_for_byte() {
    // `run --fmi 3 --clocks`: the counter's output clock cycle_tick raises the input clocks
    // cycle_reset of the plant and the controller (cosim `Loop::use_clocks`).
    let dir = scratch("clocks");
    let clocks = |_: Coupling| Options {
        clocks: true,
        ..quiet(3, false)
    };
    for (coupling, cycles) in [(Coupling::Held, 3), (Coupling::Jacobi, 2)] {
        let sc = paper(coupling, cycles);
        let name = format!("{coupling:?}");
        let (c2, t2, _) = files(&sc, &quiet(2, false), &dir.join(format!("{name}2")));
        let (ck, tk, jk) = files(&sc, &clocks(coupling), &dir.join(format!("{name}k")));
        assert!(
            ck == c2,
            "{name}: cycles.csv through the clocks differs from FMI 2.0"
        );
        assert!(
            tk == t2,
            "{name}: trace.csv through the clocks differs from FMI 2.0"
        );
        assert_eq!(
            jk["timing"]["plant_cycle"],
            "clocks cycle_tick -> cycle_reset"
        );
    }
    // --clocks without --fmi 3 is refused before anything is loaded.
    let sc = paper(Coupling::Held, 1);
    let (p, c) = native::default_fmus_of(2);
    let e = native::run(
        &sc,
        &p,
        &c,
        &Options {
            clocks: true,
            ..quiet(2, false)
        },
    )
    .expect_err("refused");
    assert!(e.to_string().contains("needs --fmi 3"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn run_error(sc: &Scenario, opts: &Options, plant: Option<&Path>) -> String {
    fmus();
    let (p, c) = native::default_fmus_of(opts.fmi);
    match native::run(sc, plant.unwrap_or(&p), &c, opts) {
        Ok(_) => panic!("the run was not refused"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn what_fmi3_cannot_run_is_refused_and_errors_name_the_fmu_the_call_and_the_reason() {
    let one = |coupling| Scenario {
        record_every: 0,
        ..paper(coupling, 1)
    };
    let e = run_error(&one(Coupling::Derivatives), &quiet(3, false), None);
    assert!(
        e.contains("no fmi3SetInputDerivatives") && e.contains("coupling \"held\""),
        "{e}"
    );
    // Model Exchange runs (the test below); with a clock path it is refused.
    let me = Options {
        model_exchange: Some(cosim::MeOptions::default()),
        ..quiet(3, true)
    };
    let e = run_error(&one(Coupling::Held), &me, None);
    assert!(
        e.contains("--plant-clock and --clocks are for Co-Simulation"),
        "{e}"
    );
    let e = run_error(&one(Coupling::Held), &quiet(2, true), None);
    assert!(e.contains("cycle_reset is FMI 3.0's"), "{e}");
    // An FMU of the other version is refused by path, both ways.
    let root = tools::workspace_root();
    let plant2 = root.join("dist/em_actuator.fmu");
    let e = run_error(&one(Coupling::Held), &quiet(3, false), Some(&plant2));
    assert!(
        e.ends_with("is an FMI 2.0 FMU, but the run is FMI 3 (--fmi 2)"),
        "{e}"
    );
    let plant3 = root.join("dist/fmi3/em_actuator.fmu");
    let e = run_error(&one(Coupling::Held), &quiet(2, false), Some(&plant3));
    assert!(
        e.ends_with("is an FMI 3.0 FMU, but the run is FMI 2 (--fmi 3)"),
        "{e}"
    );
    // The FMU's reason reaches the user through the FMI 3.0 logger.
    let mut bad = one(Coupling::Held);
    bad.controller
        .insert("cost_kind".into(), cosim::Value::Number(7.0));
    let e = run_error(&bad, &quiet(3, false), None);
    assert!(
        e.starts_with("controller: fmi3SetInt32(cost_kind) returned Error: ")
            && e.contains("outside [1, 2]"),
        "{e}"
    );
    let mut bad = one(Coupling::Held);
    bad.plant
        .insert("x_start".into(), cosim::Value::Number(9e-3));
    let e = run_error(&bad, &quiet(3, true), None);
    assert!(e.starts_with("plant: fmi3") && e.contains("i_start"), "{e}");
    // The clock is the plant's input clock; a variable that is not a clock is refused.
    let plant = Fmu3Lib::load(&plant3).unwrap();
    let p = plant.instantiate("plant", false).unwrap();
    assert_eq!(p.input_clock(cosim::CYCLE_RESET).unwrap().vrs.len(), 1);
    let e = p.input_clock("x").unwrap_err().to_string();
    assert_eq!(e, "plant: 'x' is not a clock");
    let e = p.input_clock("nothing").unwrap_err().to_string();
    assert!(e.starts_with("plant: no variable 'nothing'"), "{e}");
}

#[test]
fn model_exchange_through_fmi3_gives_the_fmi2_files_byte_for_byte() {
    // `run --fmi 3 --interface me`: the same `cosim::MeLoop` (ode_solvers' DOP853) on the FMI
    // 3.0 FMUs (fmi3InstantiateModelExchange, `Imported3` as `MeSlave`) against the FMI 2.0
    // FMUs: cycles.csv and trace.csv byte for byte. (Not the fmpy master's files: its solver is
    // scipy's, whose Q differs by ~1e-9 on FMI 2.0 already, tests/test_me_loop.py.)
    let dir = scratch("me");
    let me = |fmi| Options {
        model_exchange: Some(cosim::MeOptions::default()),
        ..quiet(fmi, false)
    };
    // The scenario's own coupling "derivatives" is no matter in Model Exchange.
    let sc = paper(Coupling::Derivatives, 3);
    let (c2, t2, j2) = files(&sc, &me(2), &dir.join("me2"));
    let (c3, t3, j3) = files(&sc, &me(3), &dir.join("me3"));
    assert!(
        c3 == c2,
        "cycles.csv: FMI 3.0 Model Exchange differs from FMI 2.0"
    );
    assert!(
        t3 == t2,
        "trace.csv: FMI 3.0 Model Exchange differs from FMI 2.0"
    );
    // The comparison can fail: three cycles learned, and Co-Simulation gives other rows.
    assert_eq!(String::from_utf8(c3.clone()).unwrap().lines().count(), 4);
    let (cs, _, _) = files(
        &paper(Coupling::Held, 3),
        &quiet(3, false),
        &dir.join("cs3"),
    );
    assert_ne!(cs, c3);
    assert_eq!(j3["interface"], "ModelExchange");
    assert_eq!(j3["fmi"], 3);
    assert_eq!(j3["fmus"]["controller"]["fmiVersion"], "3.0");
    assert_eq!(
        j3["model_exchange"]["stats"], j2["model_exchange"]["stats"],
        "the solver did the same steps"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
