//! Robustness campaign: N draws of the plant's uncertainty (δk, δη) inside stated bounds, each
//! run twice through the native master (learning and passive controller), spread over the
//! machine's cores with `std::thread` (one pair of FMU instances per thread, created on it).
//!
//! The draws are deterministic: a SplitMix64 stream from the seed, uniform in
//! [−B_k, B_k] × [−B_η, B_η] with B_k = stiffness_rel · k and B_η = damping_rel · η (k, η the
//! plant's nominal stiffness and damping), and the controller's bounds
//! `delta_stiffness_max` = B_k, `delta_damping_max` = B_η. Results do not depend on the
//! number of threads.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

use serde::Serialize;

use cosim::{fmt_g, py_repr, Scenario, Value};

use crate::native::{self, FmuLib, Options, RunOutput};

/// SplitMix64 (Steele, Lea, Flood 2014): small, fast, and good enough to place a few hundred
/// points in a rectangle reproducibly.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [−1, 1).
    pub fn symmetric(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64) * (2.0 / (1u64 << 53) as f64) - 1.0
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Draw {
    pub index: usize,
    pub delta_stiffness: f64,
    pub delta_damping: f64,
}

/// `n` draws in [−bk, bk] × [−beta, beta] from `seed`.
pub fn draws(n: usize, seed: u64, bk: f64, beta: f64) -> Vec<Draw> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|index| Draw {
            index,
            delta_stiffness: bk * rng.symmetric(),
            delta_damping: beta * rng.symmetric(),
        })
        .collect()
}

#[derive(Clone, Debug)]
pub struct Config {
    pub base: Scenario,
    pub draws: usize,
    pub seed: u64,
    /// B_k / k.
    pub stiffness_rel: f64,
    /// B_η / η.
    pub damping_rel: f64,
    pub threads: usize,
    pub plant_fmu: PathBuf,
    pub controller_fmu: PathBuf,
    pub progress: bool,
    /// Write each run's cycles.csv under `<dir>/runs/`.
    pub runs_dir: Option<PathBuf>,
}

/// What one run (passive or learning) of a draw gave.
#[derive(Clone, Debug, Default, Serialize)]
pub struct RunSummary {
    pub q_first: f64,
    pub q_final: f64,
    pub q_ratio: f64,
    pub q_min: f64,
    /// Landing errors at t_f of the last cycle: z1 [mm], z2 [mm/s].
    pub z1_end_mm: f64,
    pub z2_end_mm_s: f64,
    pub cycles_refused: usize,
    pub seconds: f64,
    pub error: Option<String>,
}

impl RunSummary {
    fn of(out: &RunOutput) -> RunSummary {
        let q = out.q();
        let last = out.cycles.last().expect("at least one cycle");
        RunSummary {
            q_first: q[0],
            q_final: *q.last().unwrap(),
            q_ratio: q.last().unwrap() / q[0],
            q_min: q.iter().copied().fold(f64::INFINITY, f64::min),
            z1_end_mm: 1e3 * last.z1_end,
            z2_end_mm_s: 1e3 * last.z2_end,
            cycles_refused: out.cycles.iter().filter(|c| c.gains_rejected).count(),
            seconds: out.timing.total_seconds,
            error: None,
        }
    }

    fn failed(e: String) -> RunSummary {
        RunSummary {
            q_first: f64::NAN,
            q_final: f64::NAN,
            q_ratio: f64::NAN,
            q_min: f64::NAN,
            z1_end_mm: f64::NAN,
            z2_end_mm_s: f64::NAN,
            error: Some(e),
            ..Default::default()
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct DrawResult {
    pub draw: Draw,
    pub passive: RunSummary,
    pub learning: RunSummary,
}

#[derive(Clone, Debug, Serialize)]
pub struct Campaign {
    pub scenario: String,
    pub cycles: usize,
    pub step_size: f64,
    pub draws: usize,
    pub seed: u64,
    pub nominal_stiffness: f64,
    pub nominal_damping: f64,
    pub bound_stiffness: f64,
    pub bound_damping: f64,
    pub stiffness_rel: f64,
    pub damping_rel: f64,
    pub threads: usize,
    pub wall_seconds: f64,
    pub results: Vec<DrawResult>,
}

fn number(params: &BTreeMap<String, Value>, name: &str, lib: &FmuLib) -> Result<f64, String> {
    match params.get(name) {
        Some(Value::Number(x)) => Ok(*x),
        Some(v) => Err(format!("plant {name} = {v:?} is not a number")),
        None => lib
            .var(name)
            .map_err(|e| e.to_string())?
            .start
            .ok_or_else(|| format!("plant {name} has no start value")),
    }
}

/// The scenario of one run of a draw.
pub fn draw_scenario(base: &Scenario, d: &Draw, bk: f64, beta: f64, learning: bool) -> Scenario {
    let mut sc = base.clone();
    sc.name = format!(
        "{}-draw{:03}-{}",
        base.name,
        d.index,
        if learning { "learning" } else { "passive" }
    );
    sc.plant
        .insert("delta_stiffness".into(), Value::Number(d.delta_stiffness));
    sc.plant
        .insert("delta_damping".into(), Value::Number(d.delta_damping));
    sc.controller
        .insert("delta_stiffness_max".into(), Value::Number(bk));
    sc.controller
        .insert("delta_damping_max".into(), Value::Number(beta));
    sc.controller
        .insert("learning".into(), Value::Bool(learning));
    sc.record_every = 0;
    sc.record_cycles.clear();
    sc
}

/// Run the campaign.
pub fn run(cfg: &Config) -> Result<Campaign, String> {
    let t0 = Instant::now();
    let plant = FmuLib::load(&cfg.plant_fmu).map_err(|e| e.to_string())?;
    let k = number(&cfg.base.plant, "spring_stiffness", &plant)?;
    let eta = number(&cfg.base.plant, "damping", &plant)?;
    drop(plant);
    let (bk, beta) = (cfg.stiffness_rel * k, cfg.damping_rel * eta);
    let draws = draws(cfg.draws, cfg.seed, bk, beta);
    let jobs: Vec<(usize, bool)> = (0..draws.len())
        .flat_map(|i| [(i, true), (i, false)])
        .collect();
    let workers = cfg.threads.clamp(1, jobs.len().max(1));
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<(usize, RunSummary)>();
    let mut summaries: Vec<Option<RunSummary>> = vec![None; jobs.len()];
    let bar = native::progress_bar(jobs.len() as u64, &cfg.base.name, cfg.progress);
    if let Some(bar) = &bar {
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} {bar:30} {pos}/{len} runs [{elapsed_precise}<{eta_precise}] {msg}",
            )
            .expect("template"),
        );
    }
    std::thread::scope(|s| {
        for _ in 0..workers {
            let tx = tx.clone();
            let (jobs, draws, next) = (&jobs, &draws, &next);
            s.spawn(move || {
                // The FMUs are loaded (and their instances created) on this thread.
                let libs = FmuLib::load(&cfg.plant_fmu)
                    .and_then(|p| FmuLib::load(&cfg.controller_fmu).map(|c| (p, c)));
                let opts = Options {
                    progress: false,
                    ..Options::default()
                };
                loop {
                    let j = next.fetch_add(1, Ordering::Relaxed);
                    if j >= jobs.len() {
                        break;
                    }
                    let (i, learning) = jobs[j];
                    let sc = draw_scenario(&cfg.base, &draws[i], bk, beta, learning);
                    let summary = match &libs {
                        Err(e) => RunSummary::failed(e.to_string()),
                        Ok((p, c)) => match native::run_loaded(p, c, &sc, &opts) {
                            Ok(out) => {
                                if let Some(dir) = &cfg.runs_dir {
                                    let path = dir.join(&sc.name);
                                    let _ = std::fs::create_dir_all(&path);
                                    if let Err(e) = cosim::records::write_cycles(
                                        &path.join("cycles.csv"),
                                        &out.cycles,
                                    ) {
                                        eprintln!("campaign: {e}");
                                    }
                                }
                                RunSummary::of(&out)
                            }
                            Err(e) => RunSummary::failed(e.to_string()),
                        },
                    };
                    if tx.send((j, summary)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        for (j, summary) in rx {
            if let Some(bar) = &bar {
                let (i, learning) = jobs[j];
                bar.set_message(format!(
                    "draw {i} {}: Q {} -> {}",
                    if learning { "learning" } else { "passive" },
                    fmt_g(summary.q_first, 4),
                    fmt_g(summary.q_final, 4)
                ));
                bar.inc(1);
            }
            summaries[j] = Some(summary);
        }
    });
    if let Some(bar) = bar {
        bar.finish();
    }
    let mut results = Vec::with_capacity(draws.len());
    for (i, d) in draws.iter().enumerate() {
        let take = |j: usize| summaries[j].clone().expect("every job reported");
        results.push(DrawResult {
            draw: d.clone(),
            learning: take(2 * i),
            passive: take(2 * i + 1),
        });
    }
    Ok(Campaign {
        scenario: cfg.base.name.clone(),
        cycles: cfg.base.cycles,
        step_size: cfg.base.step_size,
        draws: cfg.draws,
        seed: cfg.seed,
        nominal_stiffness: k,
        nominal_damping: eta,
        bound_stiffness: bk,
        bound_damping: beta,
        stiffness_rel: cfg.stiffness_rel,
        damping_rel: cfg.damping_rel,
        threads: workers,
        wall_seconds: t0.elapsed().as_secs_f64(),
        results,
    })
}

pub const CSV_COLUMNS: [&str; 17] = [
    "draw",
    "delta_stiffness",
    "delta_damping",
    "passive_Q1",
    "passive_Qfinal",
    "passive_ratio",
    "passive_z1_end_mm",
    "passive_z2_end_mm_s",
    "learning_Q1",
    "learning_Qfinal",
    "learning_ratio",
    "learning_Qmin",
    "learning_z1_end_mm",
    "learning_z2_end_mm_s",
    "learning_cycles_refused",
    "passive_error",
    "learning_error",
];

/// campaign.csv: one row per draw (the figure's data).
pub fn csv(c: &Campaign) -> String {
    let mut s = CSV_COLUMNS.join(",") + "\n";
    for r in &c.results {
        let (p, l) = (&r.passive, &r.learning);
        let clean = |e: &Option<String>| e.as_deref().unwrap_or("").replace([',', '\n', '"'], " ");
        let fields = [
            r.draw.index.to_string(),
            py_repr(r.draw.delta_stiffness),
            py_repr(r.draw.delta_damping),
            py_repr(p.q_first),
            py_repr(p.q_final),
            py_repr(p.q_ratio),
            py_repr(p.z1_end_mm),
            py_repr(p.z2_end_mm_s),
            py_repr(l.q_first),
            py_repr(l.q_final),
            py_repr(l.q_ratio),
            py_repr(l.q_min),
            py_repr(l.z1_end_mm),
            py_repr(l.z2_end_mm_s),
            l.cycles_refused.to_string(),
            clean(&p.error),
            clean(&l.error),
        ];
        s += &fields.join(",");
        s.push('\n');
    }
    s
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Aggregates over the draws, for the summary.
#[derive(Clone, Debug, Serialize)]
pub struct Aggregate {
    pub draws_ok: usize,
    pub median_learning_ratio: f64,
    pub worst_learning_ratio: f64,
    pub draws_learning_better: usize,
    pub median_abs_z2_passive_mm_s: f64,
    pub median_abs_z2_learning_mm_s: f64,
    pub worst_abs_z2_learning_mm_s: f64,
}

pub fn aggregate(c: &Campaign) -> Aggregate {
    let ok: Vec<&DrawResult> = c
        .results
        .iter()
        .filter(|r| r.passive.error.is_none() && r.learning.error.is_none())
        .collect();
    Aggregate {
        draws_ok: ok.len(),
        median_learning_ratio: median(ok.iter().map(|r| r.learning.q_ratio).collect()),
        worst_learning_ratio: ok
            .iter()
            .map(|r| r.learning.q_ratio)
            .fold(f64::NAN, f64::max),
        draws_learning_better: ok
            .iter()
            .filter(|r| r.learning.q_final < r.passive.q_final)
            .count(),
        median_abs_z2_passive_mm_s: median(
            ok.iter().map(|r| r.passive.z2_end_mm_s.abs()).collect(),
        ),
        median_abs_z2_learning_mm_s: median(
            ok.iter().map(|r| r.learning.z2_end_mm_s.abs()).collect(),
        ),
        worst_abs_z2_learning_mm_s: ok
            .iter()
            .map(|r| r.learning.z2_end_mm_s.abs())
            .fold(f64::NAN, f64::max),
    }
}

fn g(x: f64, p: usize) -> String {
    fmt_g(x, p)
}

/// campaign.md: the table, the aggregates and how the campaign scales out.
pub fn markdown(c: &Campaign, a: &Aggregate, figure: Option<&str>) -> String {
    let mut s = format!(
        "# Robustness campaign: {} draws of the plant uncertainty\n\n\
         Scenario `{}`, {} cycles per run at h = {} s, seed {}. The true plant's stiffness and \
         damping deviate from the controller's nominal model by (δk, δη), drawn uniformly in \
         |δk| ≤ {} × k = {} N/m and |δη| ≤ {} × η = {} kg/s (k = {} N/m, η = {} kg/s); the \
         controller's bounds delta_stiffness_max and delta_damping_max are set to these bounds. \
         Each draw is one learning run and one passive run (learning = false) through the native \
         master; {} threads, {} s wall time.\n\n",
        c.draws,
        c.scenario,
        c.cycles,
        g(c.step_size, 6),
        c.seed,
        g(c.stiffness_rel, 4),
        g(c.bound_stiffness, 6),
        g(c.damping_rel, 4),
        g(c.bound_damping, 6),
        g(c.nominal_stiffness, 6),
        g(c.nominal_damping, 6),
        c.threads,
        g(c.wall_seconds, 3),
    );
    s += "| draw | δk [N/m] | δη [kg/s] | passive Q(1) | passive Q(final) | learning Q(final) \
          | learning Q(final)/Q(1) | min Q learning | z2(t_f) passive [mm/s] \
          | z2(t_f) learning [mm/s] | refused gains |\n";
    s += "|---|---|---|---|---|---|---|---|---|---|---|\n";
    let mut failures = Vec::new();
    for r in &c.results {
        let (p, l) = (&r.passive, &r.learning);
        let cell = |run: &RunSummary, x: f64, digits: usize| {
            if run.error.is_some() {
                "failed".to_string()
            } else {
                g(x, digits)
            }
        };
        for (label, run) in [("passive", p), ("learning", l)] {
            if let Some(e) = &run.error {
                failures.push(format!(
                    "- draw {} ({label}): {}",
                    r.draw.index,
                    e.replace('|', "/")
                ));
            }
        }
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.draw.index,
            g(r.draw.delta_stiffness, 4),
            g(r.draw.delta_damping, 4),
            cell(p, p.q_first, 4),
            cell(p, p.q_final, 4),
            cell(l, l.q_final, 4),
            cell(l, l.q_ratio, 3),
            cell(l, l.q_min, 3),
            cell(p, p.z2_end_mm_s, 3),
            cell(l, l.z2_end_mm_s, 3),
            if l.error.is_some() {
                "-".to_string()
            } else {
                l.cycles_refused.to_string()
            }
        );
    }
    if !failures.is_empty() {
        s += "\nRuns that stopped (the FMU's reason):\n\n";
        s += &failures.join("\n");
        s.push('\n');
    }
    s += &format!(
        "\nOver the {} draws that ran: median Q(final)/Q(1) with learning {}, worst {}; learning \
         ends below the passive controller's Q in {} of {} draws. Median |z2(t_f)| (landing \
         velocity error) {} mm/s passive, {} mm/s learning (worst {} mm/s). The passive \
         controller's Q is the same every cycle, so its Q(final)/Q(1) is 1.\n",
        a.draws_ok,
        g(a.median_learning_ratio, 3),
        g(a.worst_learning_ratio, 3),
        a.draws_learning_better,
        a.draws_ok,
        g(a.median_abs_z2_passive_mm_s, 3),
        g(a.median_abs_z2_learning_mm_s, 3),
        g(a.worst_abs_z2_learning_mm_s, 3),
    );
    if let Some(fig) = figure {
        s += &format!("\n![Q(final)/Q(1) and landing velocity error per draw]({fig})\n");
    }
    s += "\n## On a cluster\n\n\
          Every run is independent (its own FMU instances, no shared state), so the campaign is \
          an embarrassingly parallel map over (draw, passive|learning). Here `std::thread` \
          spreads the runs over this machine's cores. On a cluster the same map runs on an \
          existing engine with the fmpy master as the task: `em-mes campaign` (em_mes.campaign) submits \
          one task per draw (a passive and a learning run of `master.run`) to a \
          `dask.distributed` client — a `LocalCluster` on one machine; pointing the client at a \
          `dask-scheduler` address (or a `dask-jobqueue` SLURMCluster/PBSCluster) spreads the \
          same tasks over the cluster's workers without changing the code. Each task needs only \
          the two .fmu files (shipped with the code or on a shared file system) and returns a \
          small row; the draws are made up front from the seed so results do not depend on \
          scheduling. With Ray the same is `@ray.remote` on the per-draw function and \
          `ray.get([f.remote(d) for d in draws])`.\n";
    s
}

/// Write campaign.csv, campaign.json and campaign.md to `out`.
pub fn write(out: &Path, c: &Campaign, figure: Option<&str>) -> Result<Aggregate, String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let a = aggregate(c);
    let w = |name: &str, text: String| {
        let p = out.join(name);
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))
    };
    w("campaign.csv", csv(c))?;
    let json = serde_json::json!({"campaign": c, "aggregate": a});
    w(
        "campaign.json",
        serde_json::to_string_pretty(&json).map_err(|e| e.to_string())? + "\n",
    )?;
    w("campaign.md", markdown(c, &a, figure))?;
    Ok(a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_are_deterministic_and_inside_the_bounds() {
        let a = draws(50, 7, 158.0, 0.0753);
        assert_eq!(a, draws(50, 7, 158.0, 0.0753));
        assert_ne!(a, draws(50, 8, 158.0, 0.0753));
        assert!(a
            .iter()
            .all(|d| d.delta_stiffness.abs() <= 158.0 && d.delta_damping.abs() <= 0.0753));
        // Both signs occur.
        assert!(
            a.iter().any(|d| d.delta_stiffness < 0.0) && a.iter().any(|d| d.delta_stiffness > 0.0)
        );
    }

    #[test]
    fn splitmix_reference_values() {
        // SplitMix64 from seed 0: the first outputs of the reference implementation.
        let mut r = SplitMix64::new(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
    }
}
