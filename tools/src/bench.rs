//! Benchmark phases: the same scenario, through the same loop ([`cosim::Loop`]), with the
//! FMUs reached three ways, plus the continuous-time reference:
//!
//! - `model`: the monolithic floor. The plant's and the controller's model structs driven as
//!   [`cosim::bare::Bare`] slaves: the same RK4 and the same control and learning code as the
//!   FMUs, the same sequence of calls and the same input polynomials, but no FMI at all (no
//!   state machine, no value-reference checks, no C ABI). What is left is the models' work.
//! - `instance`: through the FMI layer in safe Rust ([`cosim::Safe`]): adds the layer's
//!   bookkeeping but no C ABI, no dynamic loading.
//! - `native`: the native master through the FMUs' C ABI ([`crate::native`]).
//! - `reference`: the adaptive continuous-time reference `monolithic::run` (Dop853, rtol
//!   1e-11); `reference:RTOL` the same at another tolerance. The `bench` command also times the
//!   reference at the loosest tolerance of a ladder whose Q is as close to the rtol-1e-11 one as
//!   the native master's ("reference at equal accuracy"): the co-simulation's target is a
//!   ratio against that one.
//!
//! Each phase reports the wall time of its loop only (setup excluded), the cost Q per cycle
//! (so the phases can be checked to compute the same thing) and the peak resident memory of
//! its process (VmHWM). The `bench` command runs every phase in a child process of its own, so
//! each VmHWM belongs to one phase.

use std::time::Instant;

use cosim::bare::Bare;
use cosim::{Group, Hooks, Loop, Result, Safe, Scenario, Silent, Slave};
use fmi2_slave::VarType;
use fmu_controller::{monolithic, Controller};
use fmu_plant::Plant;
use serde::{Deserialize, Serialize};

use crate::native::{vm_hwm_kib, FmuLib};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PhaseResult {
    pub phase: String,
    pub cycles: usize,
    pub step_size: f64,
    pub macro_steps: u64,
    pub loop_seconds: f64,
    pub seconds_per_cycle: f64,
    pub us_per_macro_step: f64,
    pub q: Vec<f64>,
    pub peak_rss_kib: Option<u64>,
    /// The reference's tolerance (reference phases only).
    #[serde(default)]
    pub rtol: Option<f64>,
}

fn result(phase: &str, sc: &Scenario, steps: u64, loop_s: f64, q: Vec<f64>) -> PhaseResult {
    PhaseResult {
        phase: phase.into(),
        cycles: sc.cycles,
        step_size: sc.step_size,
        macro_steps: steps,
        loop_seconds: loop_s,
        seconds_per_cycle: loop_s / sc.cycles.max(1) as f64,
        us_per_macro_step: 1e6 * loop_s / steps.max(1) as f64,
        q,
        peak_rss_kib: vm_hwm_kib(),
        rtol: None,
    }
}

/// The one hook of a benchmark phase: the controller's Q after every cycle.
struct Costs {
    q: Group,
    values: Vec<f64>,
}

impl<P: Slave, C: Slave> Hooks<P, C> for Costs {
    fn cycle_finished(&mut self, lp: &mut Loop<P, C>, _cycle: usize) -> Result<()> {
        let mut q = [0.0];
        lp.controller.get_real(&self.q, &mut q)?;
        self.values.push(q[0]);
        Ok(())
    }
}

/// Initialize the loop on `plant` and `controller` and time the scenario's cycles.
fn time_loop<P: Slave, C: Slave>(
    phase: &str,
    sc: &Scenario,
    plant: P,
    controller: C,
) -> Result<PhaseResult> {
    let mut lp = Loop::initialize(
        plant,
        controller,
        sc.plant_parameters(),
        sc.controller_parameters(),
        sc.step_size,
        sc.coupling,
    )?;
    let mut costs = Costs {
        q: lp.controller.group(&["Q"], VarType::Real)?,
        values: Vec::with_capacity(sc.cycles),
    };
    let t = Instant::now();
    lp.run_cycles(sc.cycles, &mut costs)?;
    let loop_s = t.elapsed().as_secs_f64();
    Ok(result(phase, sc, lp.clock.k, loop_s, costs.values))
}

/// The monolithic floor: the model structs, no FMI.
pub fn model(sc: &Scenario) -> Result<PhaseResult> {
    time_loop(
        "model",
        sc,
        Bare::<Plant>::new("plant"),
        Bare::<Controller>::new("controller"),
    )
}

/// The same through the FMI layer in safe Rust (no C ABI).
pub fn instance(sc: &Scenario) -> Result<PhaseResult> {
    let plant = Safe::<Plant, Silent>::instantiate("plant", Silent, false)?;
    let controller = Safe::<Controller, Silent>::instantiate("controller", Silent, false)?;
    time_loop("instance", sc, plant, controller)
}

/// The native master's slaves: the FMUs' shared libraries through their C ABI.
pub fn native(
    sc: &Scenario,
    plant_fmu: &std::path::Path,
    controller_fmu: &std::path::Path,
) -> Result<PhaseResult> {
    let plant = FmuLib::load(plant_fmu)?;
    let controller = FmuLib::load(controller_fmu)?;
    let p = plant.instantiate("plant", false)?;
    let c = controller.instantiate("controller", false)?;
    time_loop("native", sc, p, c)
}

/// The native master on the FMUs as Model Exchange (`cosim::MeLoop`: DOP853 at the
/// reference's tolerance over both FMUs' states, through their C ABI).
pub fn native_me(
    sc: &Scenario,
    plant_fmu: &std::path::Path,
    controller_fmu: &std::path::Path,
) -> Result<PhaseResult> {
    let plant = FmuLib::load(plant_fmu)?;
    let controller = FmuLib::load(controller_fmu)?;
    let opts = crate::native::Options {
        progress: false,
        ..crate::native::Options::default()
    };
    let mut lp =
        crate::native::initialize_me(&plant, &controller, sc, &opts, cosim::MeOptions::default())?;
    lp.recorder = Some(cosim::Recorder::new(&mut lp.controller, 0, &[])?);
    let t = Instant::now();
    lp.run_cycles(sc.cycles)?;
    let loop_s = t.elapsed().as_secs_f64();
    let q = lp.recorder.as_ref().map(|r| r.q()).unwrap_or_default();
    let mut r = result("native-me", sc, lp.stats.accepted_steps, loop_s, q);
    r.rtol = Some(lp.options.rtol);
    Ok(r)
}

/// The adaptive continuous-time reference (no sampling at h).
pub fn reference(sc: &Scenario, rtol: f64) -> Result<PhaseResult> {
    let (params, start, settings) = crate::reference_setup(sc)?;
    let opts = monolithic::Options {
        rtol,
        ..monolithic::Options::default()
    };
    let t = Instant::now();
    let cycles = monolithic::run(&params, &start, &settings, sc.cycles, &opts)?;
    let loop_s = t.elapsed().as_secs_f64();
    let steps = cycles.iter().map(|c| c.steps as u64).sum();
    let mut r = result(
        "reference",
        sc,
        steps,
        loop_s,
        cycles.iter().map(|c| c.q).collect(),
    );
    r.rtol = Some(rtol);
    Ok(r)
}

/// The largest relative difference of two Q sequences (over their common cycles).
pub fn q_error(q: &[f64], reference: &[f64]) -> f64 {
    q.iter()
        .zip(reference)
        .map(|(a, b)| ((a - b) / b).abs())
        .fold(0.0, f64::max)
}

/// The tolerances tried for the reference at equal accuracy, loosest first.
pub const RTOL_LADDER: [f64; 9] = [1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11];

fn mib(kib: Option<u64>) -> String {
    kib.map_or("-".into(), |k| format!("{:.1}", k as f64 / 1024.0))
}

/// The benchmark's table (Markdown) and its data (JSON) from the phases of one run.
pub fn report(
    scenario: &std::path::Path,
    h: f64,
    phases: &[PhaseResult],
) -> (String, serde_json::Value) {
    use cosim::fmt_g;
    let get = |name: &str| phases.iter().find(|p| p.phase == name);
    let per = |name: &str| get(name).map(|p| p.seconds_per_cycle);
    let ratio = |a: &str, b: &str| match (per(a), per(b)) {
        (Some(x), Some(y)) => Some(x / y),
        _ => None,
    };
    let native_over_model = ratio("native", "model");
    let native_over_equal = ratio("native", "reference-equal");
    let native_over_reference = ratio("native", "reference");
    let q_ref = get("reference").map(|p| p.q.clone()).unwrap_or_default();
    let native_over_instance = ratio("native", "instance");
    let instance_over_model = ratio("instance", "model");
    let fmpy_over_native = ratio("fmpy", "native");
    let me_over_reference = ratio("native-me", "reference");
    // The same cycles in the same order: the cost per cycle must agree bit for bit between the
    // floor, the FMI layer, the native master and the fmpy master.
    let q_native = get("native").map(|p| p.q.clone()).unwrap_or_default();
    let q_agree: Vec<(String, bool)> = phases
        .iter()
        .filter(|p| {
            !p.phase.starts_with("reference") && p.phase != "native" && p.phase != "native-me"
        })
        .map(|p| {
            let k = p.q.len().min(q_native.len());
            (p.phase.clone(), p.q[..k] == q_native[..k])
        })
        .collect();
    let mut md = format!(
        "# Benchmark: wall time per cycle at h = {} s\n\nScenario `{}` ({} macro steps per cycle), \
         learning on; each phase in its own process, loop time only (setup excluded), no trace \
         recorded. Machine: {} cores.\n\n\
         | phase | what runs | cycles | s per cycle | µs per macro step | peak RSS [MiB] | Q(1) | Q: max rel. difference from the rtol-1e-11 reference |\n\
         |---|---|---|---|---|---|---|---|\n",
        fmt_g(h, 6),
        scenario.display(),
        phases
            .first()
            .map_or(0, |p| p.macro_steps / p.cycles.max(1) as u64),
        std::thread::available_parallelism().map_or(1, |n| n.get()),
    );
    let what = |p: &str| {
        match p {
        "model" => "monolithic floor: Plant/Controller model structs in one Rust loop, no FMI",
        "instance" => "fmi2_slave::Instance (FMI layer in safe Rust), no C ABI",
        "native" => "native master through the FMUs' C ABI (fmi crate import, raw binding)",
        "fmpy" => "fmpy master (em_mes.master, ctypes, preallocated arrays)",
        "native-me" => {
            "native master, FMUs as Model Exchange: one DOP853 over both FMUs' states (rtol 1e-11), no step h"
        }
        "reference" => "adaptive continuous-time reference monolithic::run (Dop853, rtol 1e-11)",
        "reference-equal" => {
            "the same reference at the loosest tolerance as accurate as the native master"
        }
        _ => "",
    }
    };
    for p in phases {
        let what = match (p.phase.as_str(), p.rtol) {
            ("reference-equal", Some(r)) => format!("{} (rtol {})", what(&p.phase), fmt_g(r, 2)),
            _ => what(&p.phase).to_string(),
        };
        md += &format!(
            "| {} | {} | {} | {:.4} | {} | {} | {} | {} |\n",
            p.phase,
            what,
            p.cycles,
            p.seconds_per_cycle,
            if p.phase.starts_with("reference") || p.phase == "native-me" {
                "-".to_string()
            } else {
                format!("{:.3}", p.us_per_macro_step)
            },
            mib(p.peak_rss_kib),
            p.q.first().map_or("-".into(), |q| fmt_g(*q, 8)),
            if q_ref.is_empty() || p.phase == "reference" {
                "-".to_string()
            } else {
                format!("{:.1e}", q_error(&p.q, &q_ref))
            },
        );
    }
    let r = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.2}"));
    md += &format!(
        "\nRatios (per cycle): native / reference at equal accuracy = {} (target ≤ 3), native / reference at \
         rtol 1e-11 = {}, native / monolithic floor = {} (target ≤ 2), native / FMI layer = {}, \
         FMI layer / floor = {}, fmpy / native = {} (target ≥ 20), Model Exchange native / reference at \
         the same rtol = {} (target ≤ 1.5).\n\n\
         Q per cycle bit-identical to the native master's: {}.\n",
        r(native_over_equal),
        r(native_over_reference),
        r(native_over_model),
        r(native_over_instance),
        r(instance_over_model),
        r(fmpy_over_native),
        r(me_over_reference),
        q_agree
            .iter()
            .map(|(p, ok)| format!("{p} {}", if *ok { "yes" } else { "NO" }))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let json = serde_json::json!({
        "scenario": scenario.display().to_string(), "step_size": h, "phases": phases,
        "ratios": {
            "native_over_reference_equal": native_over_equal, "native_over_reference": native_over_reference,
            "native_over_model": native_over_model, "native_over_instance": native_over_instance,
            "instance_over_model": instance_over_model, "fmpy_over_native": fmpy_over_native,
            "native_me_over_reference": me_over_reference,
        },
        "q_bit_identical_to_native": q_agree.iter().map(|(p, ok)| (p.clone(), *ok)).collect::<std::collections::BTreeMap<_, _>>(),
    });
    (md, json)
}
