//! The C ABI test of the plant FMU: `dist/em_actuator.fmu` loaded through a third-party FMI 2.0
//! importer, the `fmi` crate 0.8 (rust-fmi), exactly as a Rust co-simulation master would use it.
//!
//! The FMU is brought up to date first: `cargo build --release -p em-actuator` (a no-op when
//! nothing changed; `$CARGO`, so the same toolchain) and then, if dist/em_actuator.fmu is missing
//! or older than the library, the FMU is packaged as `fmu-pack build` does (`tools::package`).
//! So `cargo test -p tools` alone works. (The outer `cargo test` holds the build-directory lock
//! only while it compiles, not while the tests run, so calling cargo from a test does not
//! deadlock; it may wait for other cargo processes.)
//!
//! Notes on `fmi` 0.8 that shape this file:
//! - Methods that exist in both `FmiInstance` and `Common` (`enter_initialization_mode`,
//!   `exit_initialization_mode`, `reset`, `terminate`, `set_debug_logging`, `get_version`)
//!   must be called fully qualified. Here only `Common::` is used.
//! - `fmi-schema` 0.8 keeps no `unit`, `min`, `max`, `nominal`, `quantity` on a variable's
//!   `<Real>` element, and reads `dependencies=""` as an empty list, the same as an absent
//!   attribute. Units are therefore checked against the raw XML in the extracted FMU.
//! - Instances are `!Send`: every test makes its own import and instances on its own thread.
//! - FMU log messages arrive through the `log` crate (target = instance name, module path
//!   "logger"); a small capturing logger below records them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, Once, OnceLock};
use std::time::SystemTime;

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::fmi2::schema::{Causality, ScalarVariableElement, Variability};
use fmi::fmi2::Fmi2Error;
use fmi::schema::traits::FmiModelDescription;
use fmi::traits::{FmiImport, FmiStatus};
use fmi2_slave::Model;

const H: f64 = 1e-5;

// ---------------------------------------------------------------------------------------------
// Building and loading the FMU

fn run(cmd: &mut Command, what: &str) {
    let status = cmd
        .status()
        .unwrap_or_else(|e| panic!("{what}: cannot run {cmd:?}: {e}"));
    assert!(
        status.success(),
        "{what} failed ({status}). Build the FMU by hand with `cargo run -p tools --bin fmu-pack -- build` \
         from the workspace root and look at its errors."
    );
}

fn mtime(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// `dist/em_actuator.fmu`, rebuilt first if it is missing or older than the plant library.
fn fmu_path() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| {
        let root = tools::workspace_root();
        let info = &fmu_plant::Plant::INFO;
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        // Brings the library up to date with its sources; cargo decides, and does nothing when
        // nothing changed. The whole workspace, as tools/setup.sh builds it: `-p em-actuator`
        // alone resolves fmi2-slave's features differently, so it rebuilt the library (5 s) and
        // the next workspace build rebuilt it back.
        run(
            Command::new(&cargo).current_dir(&root).args([
                "build",
                "--quiet",
                "--release",
                "--workspace",
            ]),
            "cargo build --release --workspace",
        );
        let target = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target"));
        let lib = tools::built_library(&target, "release", info);
        let fmu = root
            .join("dist")
            .join(format!("{}.fmu", info.model_identifier));
        let stale = match (mtime(&fmu), mtime(&lib)) {
            (None, _) => true,
            (Some(f), Some(l)) => f < l,
            (Some(_), None) => false,
        };
        if stale {
            // What `fmu-pack build` does for this FMU (the same `tools::package`), but only for
            // the plant (the workspace build above has built the others); written beside and
            // renamed into dist/ so a concurrent reader never sees a partial zip.
            eprintln!("{} is missing or older than {}: packaging it", fmu.display(), lib.display());
            let scratch = target.join("fmi_import_test");
            let written = tools::package(info, &lib, &scratch).unwrap_or_else(|e| {
                panic!("packaging {}: {e}. Build the FMU with `cargo run -p tools --bin fmu-pack -- build`", fmu.display())
            });
            std::fs::create_dir_all(fmu.parent().unwrap()).unwrap();
            std::fs::rename(&written, &fmu)
                .unwrap_or_else(|e| panic!("moving {} to {}: {e}", written.display(), fmu.display()));
        }
        assert!(fmu.is_file(), "{} is missing", fmu.display());
        fmu
    })
}

fn import() -> Fmi2Import {
    install_logger();
    fmi::import::from_path(fmu_path())
        .unwrap_or_else(|e| panic!("importing {}: {e}", fmu_path().display()))
}

// ---------------------------------------------------------------------------------------------
// FMU log messages

struct Capture;

static RECORDS: Mutex<Vec<(String, log::Level, String)>> = Mutex::new(Vec::new());

impl log::Log for Capture {
    fn enabled(&self, _: &log::Metadata) -> bool {
        true
    }

    fn log(&self, record: &log::Record) {
        // Only the FMU's own messages (fmi-sys forwards them with module path "logger"), not the
        // importer's trace output.
        if record.module_path() == Some("logger") {
            let message = record.args().to_string();
            eprintln!("FMU log [{} {}] {message}", record.target(), record.level());
            RECORDS
                .lock()
                .unwrap()
                .push((record.target().to_owned(), record.level(), message));
        }
    }

    fn flush(&self) {}
}

fn install_logger() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        log::set_logger(&Capture).expect("no other logger in this test binary");
        log::set_max_level(log::LevelFilter::Trace);
    });
}

/// The messages the FMU logged for one instance.
fn messages(instance: &str) -> Vec<(log::Level, String)> {
    RECORDS
        .lock()
        .unwrap()
        .iter()
        .filter(|(t, _, _)| t == instance)
        .map(|(_, l, m)| (*l, m.clone()))
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Small helpers over the importer

/// Value references looked up by name in the parsed modelDescription.
struct Vrs(HashMap<String, u32>);

impl Vrs {
    fn of(import: &Fmi2Import) -> Self {
        Vrs(import
            .model_description()
            .get_model_variables()
            .map(|v| (v.name.clone(), v.value_reference))
            .collect())
    }

    fn get(&self, name: &str) -> u32 {
        *self
            .0
            .get(name)
            .unwrap_or_else(|| panic!("no variable '{name}' in the modelDescription"))
    }
}

fn get_r(inst: &mut InstanceCS, vr: u32) -> f64 {
    let mut v = [f64::NAN];
    Common::get_real(inst, &[vr], &mut v).unwrap_or_else(|e| panic!("fmi2GetReal({vr}): {e:?}"));
    v[0]
}

fn get_i(inst: &mut InstanceCS, vr: u32) -> i32 {
    let mut v = [i32::MIN];
    Common::get_integer(inst, &[vr], &mut v)
        .unwrap_or_else(|e| panic!("fmi2GetInteger({vr}): {e:?}"));
    v[0]
}

fn set_r(inst: &mut InstanceCS, vr: u32, value: f64) {
    Common::set_real(inst, &[vr], &[value])
        .unwrap_or_else(|e| panic!("fmi2SetReal({vr}, {value}): {e:?}"));
}

fn set_i(inst: &mut InstanceCS, vr: u32, value: i32) {
    Common::set_integer(inst, &[vr], &[value])
        .unwrap_or_else(|e| panic!("fmi2SetInteger({vr}, {value}): {e:?}"));
}

/// One communication step from `*t`; advances `*t` the same way the FMU does (t + h).
fn step(inst: &InstanceCS, t: &mut f64, h: f64) {
    CoSimulation::do_step(inst, *t, h, true)
        .unwrap_or_else(|e| panic!("fmi2DoStep({t}, {h}): {e:?}"));
    *t += h;
}

/// Instantiate, set up the experiment, set the given parameters (by name) and enter
/// Initialization Mode. The caller reads calculated parameters and exits initialization.
fn instantiate_and_enter_init(
    import: &Fmi2Import,
    name: &str,
    params: &[(&str, f64)],
) -> InstanceCS {
    let vrs = Vrs::of(import);
    let mut inst = import
        .instantiate_cs(name, false, false)
        .expect("fmi2Instantiate");
    Common::setup_experiment(&mut inst, Some(1e-10), 0.0, None).expect("fmi2SetupExperiment");
    for &(p, value) in params {
        set_r(&mut inst, vrs.get(p), value);
    }
    Common::enter_initialization_mode(&mut inst).expect("fmi2EnterInitializationMode");
    inst
}

fn initialized(import: &Fmi2Import, name: &str, params: &[(&str, f64)]) -> InstanceCS {
    let mut inst = instantiate_and_enter_init(import, name, params);
    Common::exit_initialization_mode(&mut inst).expect("fmi2ExitInitializationMode");
    inst
}

const OUTPUTS: [&str; 5] = ["x", "v", "acc", "i", "magnetic_force"];

/// The bit patterns of every output after a step (Real outputs and the Integer `resets`).
fn output_bits(inst: &mut InstanceCS, vrs: &Vrs) -> Vec<u64> {
    let real_vrs: Vec<u32> = OUTPUTS.iter().map(|n| vrs.get(n)).collect();
    let mut values = vec![0.0; real_vrs.len()];
    Common::get_real(inst, &real_vrs, &mut values).expect("fmi2GetReal outputs");
    let mut bits: Vec<u64> = values.iter().map(|v| v.to_bits()).collect();
    bits.push(get_i(inst, vrs.get("resets")) as u64);
    bits
}

/// The input sequence replayed in the FMU state tests: a voltage wobbling around the holding
/// voltage, set anew before every step, and `cycle` raised from `cycle_before` to
/// `cycle_before + 1` before step 20 (a reset inside the trace). Returns the outputs after each
/// step.
fn drive(
    inst: &mut InstanceCS,
    vrs: &Vrs,
    t: &mut f64,
    u_hold: f64,
    cycle_before: i32,
    steps: usize,
) -> Vec<Vec<u64>> {
    let (u, cycle) = (vrs.get("u"), vrs.get("cycle"));
    let mut trace = Vec::with_capacity(steps);
    for k in 0..steps {
        set_r(inst, u, u_hold * (1.0 + 0.02 * ((k as f64) * 0.7).sin()));
        if k == 20 {
            set_i(inst, cycle, cycle_before + 1);
        }
        step(inst, t, H);
        trace.push(output_bits(inst, vrs));
    }
    trace
}

// ---------------------------------------------------------------------------------------------
// The tests

/// The importer parses the modelDescription: identity, capability flags, every variable of the
/// table with its value reference, causality and variability; the units through the raw XML.
#[test]
fn model_description_is_parsed() {
    let import = import();
    let md = import.model_description();
    let info = &fmu_plant::Plant::INFO;

    assert_eq!(md.fmi_version, "2.0");
    assert_eq!(md.model_name, info.model_name);
    // The FMU in dist/ is the one of the current variable table (same generated GUID).
    let current: fmi::fmi2::schema::Fmi2ModelDescription = FmiModelDescription::deserialize(
        &fmi2_slave::xml::model_description_of::<fmu_plant::Plant>(),
    )
    .expect("fmi-schema parses the generated modelDescription");
    assert_eq!(md.guid, current.guid, "dist/em_actuator.fmu is stale");
    assert!(
        md.guid.starts_with('{') && md.guid.ends_with('}'),
        "guid {}",
        md.guid
    );
    let me = md
        .model_exchange
        .as_ref()
        .expect("<ModelExchange> beside <CoSimulation>");
    assert_eq!(me.model_identifier, "em_actuator");
    let cs = md.co_simulation.as_ref().expect("<CoSimulation>");
    assert_eq!(cs.model_identifier, "em_actuator");
    assert_eq!(cs.can_get_and_set_fmu_state, Some(true));
    assert_eq!(cs.can_serialize_fmu_state, Some(true));
    assert_eq!(cs.can_handle_variable_communication_step_size, Some(true));
    assert_eq!(cs.can_interpolate_inputs, Some(true));
    assert_eq!(cs.max_output_derivative_order, Some(0));
    assert_eq!(cs.can_not_use_memory_management_functions, Some(true));
    assert_eq!(cs.provides_directional_derivative, Some(false));
    let de = md.default_experiment.as_ref().expect("<DefaultExperiment>");
    assert_eq!(
        (de.start_time, de.stop_time, de.step_size),
        (Some(0.0), Some(1.0), Some(1e-5))
    );

    // Every variable of the table, in order, with its value reference.
    assert_eq!(md.num_variables(), fmu_plant::VARIABLES.len());
    assert_eq!(md.num_variables(), 27); // with der(x), der(v), der(i)
    for (sv, var) in md.get_model_variables().zip(fmu_plant::VARIABLES) {
        assert_eq!(sv.name, var.name);
        assert_eq!(sv.value_reference, var.vr, "{}", var.name);
        assert_eq!(
            sv.causality.to_string(),
            var.causality.xml_name(),
            "{}",
            var.name
        );
        assert_eq!(
            sv.variability.map(|v| v.to_string()).as_deref(),
            Some(var.variability.xml_name()),
            "{}",
            var.name
        );
    }
    let vrs = Vrs::of(&import);
    for (name, vr) in [
        ("delta_stiffness", fmu_plant::vr::DELTA_STIFFNESS),
        ("v_start", fmu_plant::vr::V_START),
        ("i_start", fmu_plant::vr::I_START),
        ("u", fmu_plant::vr::U),
        ("cycle", fmu_plant::vr::CYCLE),
        ("x", fmu_plant::vr::X),
        ("i", fmu_plant::vr::I),
    ] {
        assert_eq!(vrs.get(name), vr, "{name}");
    }
    let cycle = md.model_variable_by_name("cycle").unwrap();
    assert_eq!(cycle.causality, Causality::Input);
    assert_eq!(cycle.variability, Some(Variability::Discrete));
    assert!(matches!(cycle.elem, ScalarVariableElement::Integer(ref i) if i.start == Some(0)));
    let u = md.model_variable_by_name("u").unwrap();
    assert!(u.is_continuous_input());
    assert!(matches!(u.elem, ScalarVariableElement::Real(ref r) if r.start == Some(0.0)));
    assert!(matches!(
        md.model_variable_by_name("i_start").unwrap().causality,
        Causality::CalculatedParameter
    ));

    // ModelStructure: 6 outputs, 10 initial unknowns (with der(x), der(v), der(i)). `dependencies=""` (outputs depend on the
    // state only) is read as an empty Vec, which the crate cannot tell from "no attribute".
    assert_eq!(md.model_structure.outputs.unknowns.len(), 6);
    assert_eq!(md.model_structure.initial_unknowns.unknowns.len(), 10);
    // The outputs depend on the continuous states x, v, i (indices 16, 17, 19) only, which are
    // knowns in Model Exchange.
    assert!(md
        .model_structure
        .outputs
        .unknowns
        .iter()
        .all(|u| u.dependencies.iter().all(|d| [16, 17, 19].contains(d))));
    assert_eq!(
        md.num_states(),
        3,
        "x, v, i: the <Derivatives> of Model Exchange"
    );

    // UnitDefinitions are parsed (names and base units)...
    let units = md.unit_definitions.as_ref().expect("<UnitDefinitions>");
    let unit_names: Vec<&str> = units.units.iter().map(|u| u.name.as_str()).collect();
    for unit in ["m", "m/s", "A", "V"] {
        assert!(
            unit_names.contains(&unit),
            "unit {unit} not in {unit_names:?}"
        );
    }
    let volt = units
        .units
        .iter()
        .find(|u| u.name == "V")
        .unwrap()
        .base_unit
        .as_ref()
        .unwrap();
    assert_eq!(
        (volt.kg, volt.m, volt.s, volt.a),
        (Some(1), Some(2), Some(-3), Some(-1))
    );
    let log_categories = md.log_categories.as_ref().expect("<LogCategories>");
    assert!(log_categories
        .categories
        .iter()
        .any(|c| c.name == "logStatusError"));

    // ...but the variable's own `unit` is not kept by fmi-schema 0.8: read it from the XML the
    // importer extracted.
    let xml = std::fs::read_to_string(import.archive_path().join("modelDescription.xml")).unwrap();
    for (name, unit) in [("x", "m"), ("v", "m/s"), ("i", "A"), ("u", "V")] {
        assert_eq!(
            raw_unit(&xml, name).as_deref(),
            Some(unit),
            "unit of {name}"
        );
        let table = fmu_plant::VARIABLES
            .iter()
            .find(|v| v.name == name)
            .unwrap();
        assert_eq!(table.unit, Some(unit));
    }
    let reserialized = md
        .serialize()
        .expect("fmi-schema writes the description back");
    let kept = ["unit=", "min=", "max="]
        .iter()
        .filter(|a| reserialized.contains(*a))
        .count();
    eprintln!("fmi-schema 0.8 round trip keeps {kept} of unit/min/max on variables (the source XML has all three)");

    // The binary the importer loads agrees.
    let inst = import
        .instantiate_cs("md", false, false)
        .expect("fmi2Instantiate");
    assert_eq!(Common::get_version(&inst), "2.0");
    assert_eq!(Common::get_types_platform(&inst), "default");
}

/// The `unit` attribute of variable `name` in a raw modelDescription.xml.
fn raw_unit(xml: &str, name: &str) -> Option<String> {
    let start = xml.find(&format!("<ScalarVariable name=\"{name}\""))?;
    let body = &xml[start..start + xml[start..].find("</ScalarVariable>")?];
    let at = body.find(" unit=\"")? + 7;
    Some(body[at..at + body[at..].find('"')?].to_owned())
}

/// With v_start = 0 and u = R·i_start the plant starts at an equilibrium and stays there for 100
/// steps of 1e-5 s; i_start reflects the parameter delta_stiffness set by value reference.
#[test]
fn equilibrium_holds_for_100_steps() {
    let import = import();
    let vrs = Vrs::of(&import);
    let delta_k = 0.05 * 1.58e5;
    let mut inst = instantiate_and_enter_init(
        &import,
        "equilibrium",
        &[("delta_stiffness", delta_k), ("v_start", 0.0)],
    );

    // i_start is a calculatedParameter: readable in Initialization Mode. Check it against the
    // closed form a·i²/(2(b+x)²) = (k + Δk)(x0 − x) with the parameter values the FMU reports.
    let i_start = get_r(&mut inst, vrs.get("i_start"));
    let p = |name: &str, inst: &mut InstanceCS| get_r(inst, vrs.get(name));
    let (k, x0, a, b) = (
        p("spring_stiffness", &mut inst),
        p("spring_rest_position", &mut inst),
        p("coil_a", &mut inst),
        p("coil_b", &mut inst),
    );
    let (x_start, r) = (p("x_start", &mut inst), p("coil_resistance", &mut inst));
    assert_eq!(p("delta_stiffness", &mut inst), delta_k);
    assert_eq!(p("v_start", &mut inst), 0.0);
    let expected = (b + x_start) * (2.0 * (k + delta_k) * (x0 - x_start) / a).sqrt();
    assert!(
        (i_start - expected).abs() <= 1e-12 * expected,
        "i_start {i_start} vs {expected}"
    );
    let nominal = (b + x_start) * (2.0 * k * (x0 - x_start) / a).sqrt();
    assert!(
        (i_start / nominal - (1.05f64).sqrt()).abs() < 1e-12,
        "delta_stiffness took effect"
    );

    Common::exit_initialization_mode(&mut inst).expect("fmi2ExitInitializationMode");
    set_r(&mut inst, vrs.get("u"), r * i_start);

    let (x, v, i) = (vrs.get("x"), vrs.get("v"), vrs.get("i"));
    let mut t = 0.0;
    let (mut dx, mut dv, mut di) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..100 {
        step(&inst, &mut t, H);
        let mut s = [0.0; 3];
        Common::get_real(&mut inst, &[x, v, i], &mut s).unwrap();
        dx = dx.max((s[0] - x_start).abs() / x_start);
        di = di.max((s[2] - i_start).abs() / i_start);
        // Velocity relative to the scale x_start / (100 h): the speed that would move the
        // armature by x_start over the run.
        dv = dv.max(s[1].abs() / (x_start / (100.0 * H)));
    }
    eprintln!("equilibrium over 100 steps: max relative deviation x {dx:e}, v {dv:e}, i {di:e}");
    assert!(
        dx <= 1e-9 && dv <= 1e-9 && di <= 1e-9,
        "x {dx:e}, v {dv:e}, i {di:e}"
    );
    assert!((t - 100.0 * H).abs() < 1e-15);
    assert_eq!(get_i(&mut inst, vrs.get("resets")), 0);
    Common::terminate(&mut inst).expect("fmi2Terminate");
}

/// Raising the Integer input `cycle` before a step makes the outputs after that step exactly the
/// reset state (x_start, v_start, i_start); `resets` counts it.
#[test]
fn cycle_reset_restores_the_start_state() {
    let import = import();
    let vrs = Vrs::of(&import);
    let mut inst = initialized(&import, "cycle", &[]);
    Common::set_debug_logging(&mut inst, true, &["logEvents"])
        .expect("fmi2SetDebugLogging(logEvents)");
    let x_start = get_r(&mut inst, vrs.get("x_start"));
    let v_start = get_r(&mut inst, vrs.get("v_start"));
    let i_start = get_r(&mut inst, vrs.get("i_start"));
    assert!(v_start != 0.0, "the default v_start moves the armature");
    let r = get_r(&mut inst, vrs.get("coil_resistance"));
    let (x, v, i, cycle, resets) = (
        vrs.get("x"),
        vrs.get("v"),
        vrs.get("i"),
        vrs.get("cycle"),
        vrs.get("resets"),
    );
    let state = |inst: &mut InstanceCS| {
        let mut s = [0.0; 3];
        Common::get_real(inst, &[x, v, i], &mut s).unwrap();
        s
    };
    assert_eq!(
        state(&mut inst).map(f64::to_bits),
        [x_start, v_start, i_start].map(f64::to_bits)
    );

    // Drive away from the start state.
    set_r(&mut inst, vrs.get("u"), 0.9 * r * i_start);
    let mut t = 0.0;
    for _ in 0..30 {
        step(&inst, &mut t, H);
    }
    let moved = state(&mut inst);
    assert!(
        moved[0] != x_start && moved[1] != v_start && moved[2] != i_start,
        "{moved:?}"
    );
    assert_eq!(get_i(&mut inst, resets), 0);

    // The step that sees cycle = 1 ends in the reset state, bit for bit.
    set_i(&mut inst, cycle, 1);
    step(&inst, &mut t, H);
    assert_eq!(
        state(&mut inst).map(f64::to_bits),
        [x_start, v_start, i_start].map(f64::to_bits)
    );
    assert_eq!(get_i(&mut inst, resets), 1);

    // An unchanged cycle integrates on; the next change resets again.
    step(&inst, &mut t, H);
    assert_ne!(state(&mut inst)[0].to_bits(), x_start.to_bits());
    assert_eq!(get_i(&mut inst, resets), 1);
    set_i(&mut inst, cycle, 2);
    step(&inst, &mut t, H);
    assert_eq!(
        state(&mut inst).map(f64::to_bits),
        [x_start, v_start, i_start].map(f64::to_bits)
    );
    assert_eq!(get_i(&mut inst, resets), 2);
    // With logEvents on, each reset is logged (status OK, so log level Info).
    let events: Vec<String> = messages("cycle")
        .into_iter()
        .filter(|(l, m)| *l == log::Level::Info && m.contains("state reset"))
        .map(|(_, m)| m)
        .collect();
    assert_eq!(events.len(), 2, "{events:?}");
    assert!(
        events[0].contains("cycle 0 -> 1") && events[1].contains("cycle 1 -> 2"),
        "{events:?}"
    );
    Common::terminate(&mut inst).expect("fmi2Terminate");
}

/// fmi2GetFMUstate / fmi2SetFMUstate: the run continued from a restored state is bit-identical
/// to the run from the original; the same through fmi2SerializeFMUstate /
/// fmi2DeSerializeFMUstate, in the same instance and in another one.
#[test]
fn fmu_state_round_trip_is_bit_identical() {
    const N: usize = 60;
    let import = import();
    let vrs = Vrs::of(&import);
    let mut inst = initialized(&import, "state", &[("v_start", 0.0)]);
    let u_hold =
        get_r(&mut inst, vrs.get("coil_resistance")) * get_r(&mut inst, vrs.get("i_start"));

    let mut t = 0.0;
    drive(&mut inst, &vrs, &mut t, u_hold, 0, 10); // no cycle change within 10 steps
    let t_saved = t;
    let saved = inst.get_fmu_state().expect("fmi2GetFMUstate");

    // cycle is 0 in the saved state: each run from it resets once, before its step 20.
    let original = drive(&mut inst, &vrs, &mut t, u_hold, 0, N);
    assert!(
        original.windows(2).all(|w| w[0] != w[1]),
        "the state moves at every step"
    );
    assert_eq!(original[N - 1][5], 1, "the trace contains one cycle reset");

    // Restore in the same instance and replay the same inputs from the saved time.
    inst.set_fmu_state(&saved).ok().expect("fmi2SetFMUstate");
    let mut t2 = t_saved;
    let replay = drive(&mut inst, &vrs, &mut t2, u_hold, 0, N);
    assert_eq!(replay, original, "restored run differs from the original");

    // Serialized state: capability canSerializeFMUstate; the fmi crate exposes it.
    let bytes = inst
        .serialize_fmu_state(&saved)
        .expect("fmi2SerializeFMUstate");
    assert!(!bytes.is_empty());
    let from_bytes = inst
        .deserialize_fmu_state(&bytes)
        .expect("fmi2DeSerializeFMUstate");
    inst.set_fmu_state(&from_bytes)
        .ok()
        .expect("fmi2SetFMUstate of a deserialized state");
    let mut t3 = t_saved;
    assert_eq!(
        drive(&mut inst, &vrs, &mut t3, u_hold, 0, N),
        original,
        "deserialized run differs"
    );

    // Into another instance with other parameters: the state carries the parameters, inputs and
    // time, so this instance continues the first one's run.
    let mut other = initialized(&import, "state-other", &[("delta_stiffness", 1e3)]);
    let moved = other
        .deserialize_fmu_state(&bytes)
        .expect("fmi2DeSerializeFMUstate in another instance");
    other
        .set_fmu_state(&moved)
        .ok()
        .expect("fmi2SetFMUstate in another instance");
    let mut t4 = t_saved;
    assert_eq!(
        drive(&mut other, &vrs, &mut t4, u_hold, 0, N),
        original,
        "run in another instance differs"
    );

    // Garbage is refused with fmi2Error. The instance goes on from an FMU state saved before the
    // errors (update_fmu_state = fmi2GetFMUstate into the existing slot), exactly like `other`,
    // which is at the same point and saw no errors.
    inst.update_fmu_state(&saved)
        .ok()
        .expect("fmi2GetFMUstate into an existing state");
    assert!(matches!(
        inst.deserialize_fmu_state(b"not a state"),
        Err(Fmi2Error::Error)
    ));
    let mut truncated = bytes.clone();
    truncated.truncate(bytes.len() / 2);
    assert!(matches!(
        inst.deserialize_fmu_state(&truncated),
        Err(Fmi2Error::Error)
    ));
    inst.set_fmu_state(&saved)
        .ok()
        .expect("fmi2SetFMUstate after the errors");
    assert_eq!(t3, t4);
    assert_eq!(
        drive(&mut inst, &vrs, &mut t3, u_hold, 1, 25),
        drive(&mut other, &vrs, &mut t4, u_hold, 1, 25),
        "after the errors and the restore, inst no longer follows other"
    );
    assert!(messages("state")
        .iter()
        .any(|(l, m)| *l == log::Level::Error && m.contains("fmi2DeSerializeFMUstate")));
}

/// Bad calls through the importer come back as fmi2Error with a logged reason. After each one
/// the instance is brought back the way FMI 2.0 allows after an error (fmi2SetFMUstate to a
/// state saved before it); at the end fmi2Reset, a new initialization and a run, then
/// fmi2FreeInstance. A Discard from the physics ends in fmi2Terminated and is left by fmi2Reset.
#[test]
fn bad_calls_return_errors_and_the_instance_recovers() {
    let import = import();
    let vrs = Vrs::of(&import);
    let name = "bad-calls";
    let mut inst = initialized(&import, name, &[]);
    let (u, x) = (vrs.get("u"), vrs.get("x"));
    let mut t = 0.0;
    step(&inst, &mut t, H);
    let good = inst.get_fmu_state().expect("fmi2GetFMUstate");
    let x_good = get_r(&mut inst, x);

    type BadCall = fn(&mut InstanceCS, u32) -> Result<fmi::fmi2::Fmi2Res, Fmi2Error>;
    let bad_calls: [(&str, BadCall, &str); 10] = [
        (
            "doStep h = -1",
            |i, _| CoSimulation::do_step(i, H, -1.0, true),
            "communicationStepSize -1",
        ),
        (
            "doStep h = NaN",
            |i, _| CoSimulation::do_step(i, H, f64::NAN, true),
            "communicationStepSize NaN",
        ),
        (
            "doStep from a wrong time",
            |i, _| CoSimulation::do_step(i, 0.5, H, true),
            "does not continue",
        ),
        (
            "u = NaN",
            |i, u| Common::set_real(i, &[u], &[f64::NAN]),
            "NaN",
        ),
        (
            "u = inf",
            |i, u| Common::set_real(i, &[u], &[f64::INFINITY]),
            "inf",
        ),
        (
            "set a fixed parameter",
            |i, _| Common::set_real(i, &[0], &[1.0]),
            "mass",
        ),
        (
            "Integer set on a Real",
            |i, u| Common::set_integer(i, &[u], &[1]),
            "Real variable",
        ),
        (
            "unknown value reference",
            |i, _| Common::get_real(i, &[999], &mut [0.0]),
            "999",
        ),
        (
            "exit init in step mode",
            |i, _| Common::exit_initialization_mode(i),
            "not allowed",
        ),
        (
            "unknown log category",
            |i, _| Common::set_debug_logging(i, true, &["noSuchCategory"]),
            "noSuchCategory",
        ),
    ];
    for (what, call, needle) in bad_calls {
        let before = messages(name).len();
        let result = call(&mut inst, u);
        assert!(
            matches!(result, Err(Fmi2Error::Error)),
            "{what}: {result:?}"
        );
        let logged = messages(name);
        assert!(
            logged[before..]
                .iter()
                .any(|(l, m)| *l == log::Level::Error && m.contains(needle)),
            "{what}: no logged error mentions '{needle}': {:?}",
            &logged[before..]
        );
        inst.set_fmu_state(&good)
            .ok()
            .unwrap_or_else(|e| panic!("{what}: fmi2SetFMUstate after the error: {e:?}"));
        assert_eq!(
            get_r(&mut inst, x).to_bits(),
            x_good.to_bits(),
            "{what}: the error changed the state"
        );
    }
    // Restored: the run goes on from the saved step.
    step(&inst, &mut t, H);

    // Reset goes back to "instantiated": set up, initialize, and run again from t = 0.
    assert!(matches!(
        CoSimulation::do_step(&inst, 0.0, -1.0, true),
        Err(Fmi2Error::Error)
    ));
    Common::reset(&mut inst).expect("fmi2Reset after an error");
    Common::setup_experiment(&mut inst, None, 0.0, Some(1e-3))
        .expect("fmi2SetupExperiment after reset");
    Common::enter_initialization_mode(&mut inst).expect("fmi2EnterInitializationMode after reset");
    Common::exit_initialization_mode(&mut inst).expect("fmi2ExitInitializationMode after reset");
    let mut t = 0.0;
    for _ in 0..10 {
        step(&inst, &mut t, H);
    }
    assert!(get_r(&mut inst, x).is_finite());
    // The stop time given to fmi2SetupExperiment is enforced.
    assert!(matches!(
        CoSimulation::do_step(&inst, t, 1.0, true),
        Err(Fmi2Error::Error)
    ));
    Common::reset(&mut inst).expect("fmi2Reset");
    drop(inst); // fmi2FreeFMUstate for the saved state, then fmi2FreeInstance

    // A step the physics cannot take is a Discard with fmi2Terminated = true: a huge voltage
    // pulls the armature shut.
    let mut inst = initialized(&import, "discard", &[]);
    set_r(&mut inst, u, 1e6);
    let mut t = 0.0;
    let mut status = Ok(fmi::fmi2::Fmi2Res::OK);
    for _ in 0..10_000 {
        status = CoSimulation::do_step(&inst, t, H, true);
        if status.is_err() {
            break;
        }
        t += H;
    }
    assert!(matches!(status, Err(Fmi2Error::Discard)), "{status:?}");
    assert!(CoSimulation::terminated(&mut inst).expect("fmi2GetBooleanStatus(fmi2Terminated)"));
    let last = CoSimulation::last_successful_time(&mut inst)
        .expect("fmi2GetRealStatus(fmi2LastSuccessfulTime)");
    assert_eq!(last, t, "last successful time");
    assert!(
        matches!(
            CoSimulation::do_step(&inst, t, H, true),
            Err(Fmi2Error::Error)
        ),
        "no step in stepFailed"
    );
    Common::reset(&mut inst).expect("fmi2Reset from stepFailed");
}

/// Two instances (and a second import of the same FMU) live at once in this process and do not
/// interfere: each one's trace is bit-identical to the same run made alone, also while one of
/// them keeps failing calls (and recovering from a saved FMU state) in between.
#[test]
fn instances_do_not_interfere() {
    const N: usize = 50;
    let import = import();
    let vrs = Vrs::of(&import);
    let params_a: &[(&str, f64)] = &[("v_start", 0.0)];
    let params_b: &[(&str, f64)] = &[("delta_stiffness", 7.9e3), ("x_start", 2e-4)];
    let u = vrs.get("u");
    let hold = |inst: &mut InstanceCS, scale: f64| {
        let u_hold =
            scale * get_r(inst, vrs.get("coil_resistance")) * get_r(inst, vrs.get("i_start"));
        set_r(inst, u, u_hold);
    };

    let run_alone = |name: &str, params: &[(&str, f64)], u_scale: f64| {
        let mut inst = initialized(&import, name, params);
        hold(&mut inst, u_scale);
        let mut t = 0.0;
        (0..N)
            .map(|_| {
                step(&inst, &mut t, H);
                output_bits(&mut inst, &vrs)
            })
            .collect::<Vec<_>>()
    };
    let alone_a = run_alone("alone-a", params_a, 1.0);
    let alone_b = run_alone("alone-b", params_b, 0.8);
    assert_ne!(alone_a, alone_b);

    let second_import = self::import();
    assert_ne!(
        second_import.archive_path(),
        import.archive_path(),
        "two extractions"
    );
    let mut a = initialized(&import, "a", params_a);
    let mut b = initialized(&import, "b", params_b);
    let mut c = initialized(&second_import, "c", params_b);
    hold(&mut a, 1.0);
    hold(&mut b, 0.8);
    hold(&mut c, 0.8);
    let b_saved = b.get_fmu_state().expect("fmi2GetFMUstate");
    let (mut ta, mut tb, mut tc) = (0.0, 0.0, 0.0);
    let (mut trace_a, mut trace_b, mut trace_c) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..N {
        // Interleave in a changing order; b fails a call and is restored between a's steps.
        if k % 2 == 0 {
            step(&a, &mut ta, H);
            step(&b, &mut tb, H);
        } else {
            step(&b, &mut tb, H);
            b.update_fmu_state(&b_saved)
                .ok()
                .expect("fmi2GetFMUstate into the saved state");
            assert!(CoSimulation::do_step(&b, tb, -H, true).is_err());
            step(&a, &mut ta, H);
            b.set_fmu_state(&b_saved)
                .ok()
                .expect("fmi2SetFMUstate after the error");
        }
        step(&c, &mut tc, H);
        trace_a.push(output_bits(&mut a, &vrs));
        trace_c.push(output_bits(&mut c, &vrs));
        trace_b.push(output_bits(&mut b, &vrs));
    }
    assert_eq!(trace_a, alone_a, "instance a was disturbed by b or c");
    assert_eq!(trace_b, alone_b, "instance b was disturbed by a or c");
    assert_eq!(
        trace_c, alone_b,
        "instance c (second import) differs from the same run alone"
    );

    // Log messages carry the instance name they belong to.
    assert_eq!(
        messages("b")
            .iter()
            .filter(|(l, _)| *l == log::Level::Error)
            .count(),
        N / 2
    );
    assert!(
        messages("a").is_empty() && messages("c").is_empty(),
        "a: {:?}, c: {:?}",
        messages("a"),
        messages("c")
    );
    drop(b);
    // a and c still work after b is freed.
    step(&a, &mut ta, H);
    step(&c, &mut tc, H);
    assert!(get_r(&mut a, vrs.get("x")).is_finite() && get_r(&mut c, vrs.get("x")).is_finite());
}
