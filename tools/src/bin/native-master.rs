//! native-master: the project's loop (cosim::Loop) in Rust, through the FMUs' C ABI. The
//! same scenario files and the same outputs (trace.csv, cycles.csv, run.json) as the fmpy
//! master. `native-master help` (or `--help` on any command) prints the options.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use clap::{Args, Parser, Subcommand};
use cosim::{fmt_g, py_repr, Scenario};
use fmi2_slave::Model;
use tools::bench::{self, PhaseResult};
use tools::campaign;
use tools::native::{self, FmuLib, Options, RunOutput};

#[derive(Parser)]
#[command(
    name = "native-master",
    about = "The co-simulation loop of the project (plant and learning controller) through the FMUs' C ABI: \
             the same scenario files and outputs as the fmpy master"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// One run of a scenario.
    ///
    /// Writes trace.csv, cycles.csv and run.json. Default output directory:
    /// ./<name> (in the directory the command runs in).
    Run {
        #[command(flatten)]
        common: Common,
    },
    /// Warm up, save both FMUs' states, run variants from there.
    ///
    /// Warm up W cycles, save both FMUs' states (fmi2GetFMUstate), then run every variant from
    /// the restored states (fmi2SetFMUstate) without redoing the warm-up. Writes DIR/warmup/,
    /// DIR/NAME/ (trace.csv, cycles.csv, run.json) and DIR/branch.json. Default DIR:
    /// ./<name>-branch.
    Branch {
        #[command(flatten)]
        common: Common,
        /// Cycles before the FMU states are saved.
        #[arg(long, value_name = "W")]
        warmup: usize,
        /// NAME:cycles=N[,step_size=H][,[plant.|controller.]PARAM=VALUE...]: further cycles, a
        /// communication step, and values of tunable parameters set after the restore (the
        /// controller's only tunable ones are K1_external..k_external, used with
        /// external_gains = true and applied from the next cycle start). A fixed parameter is
        /// refused before the warm-up, with the FMU's list of tunable parameters.
        #[arg(long = "variant", value_name = "SPEC", required = true)]
        variants: Vec<String>,
    },
    /// Robustness campaign over draws of the plant's uncertainty, on all cores.
    ///
    /// N draws of (delta_stiffness, delta_damping), uniform in |dk| <= R_k k and
    /// |deta| <= R_eta eta, each a learning and a passive run; the controller's delta_*_max
    /// are set to the bounds. Writes campaign.csv, campaign.json, campaign.md, campaign.png
    /// and runs/<run>/cycles.csv. Default DIR: ./<name>-campaign.
    Campaign {
        #[command(flatten)]
        common: Common,
        #[arg(long, default_value_t = 8)]
        draws: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// R_k, the bound on |delta_stiffness| relative to the spring stiffness.
        #[arg(long, default_value_t = 1e-3)]
        stiffness_rel: f64,
        /// R_eta, the bound on |delta_damping| relative to the damping.
        #[arg(long, default_value_t = 1e-2)]
        damping_rel: f64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Do not draw campaign.png.
        #[arg(long)]
        no_figure: bool,
        /// The Python that draws the figure (default .venv/bin/python).
        #[arg(long)]
        python: Option<PathBuf>,
    },
    /// Wall time per cycle through the layers, each phase in its own process.
    ///
    /// Wall time per cycle of the monolithic floor (model structs, no FMI), the FMI layer
    /// without C ABI, the native master, the fmpy master and the adaptive reference, each in
    /// a child process of its own (peak memory per phase). Default DIR: ./bench.
    Bench {
        /// The scenario (default scenarios/paper.json).
        scenario: Option<PathBuf>,
        #[arg(long, default_value_t = 1e-5)]
        step_size: f64,
        #[arg(long, default_value_t = 3)]
        cycles: usize,
        #[arg(long, default_value_t = 1)]
        fmpy_cycles: usize,
        /// Cycles of the reference phases (their Q is compared with the native master's over the
        /// common cycles; default: --cycles).
        #[arg(long)]
        reference_cycles: Option<usize>,
        /// Leave out the fmpy phase.
        #[arg(long)]
        no_fmpy: bool,
        #[arg(long)]
        python: Option<PathBuf>,
        #[arg(long)]
        out: Option<PathBuf>,
        #[command(flatten)]
        fmus: Fmus,
    },
    /// One phase of `bench`, in this process (what `bench` runs in its children).
    #[command(hide = true)]
    BenchPhase {
        phase: String,
        #[command(flatten)]
        common: Common,
    },
}

#[derive(Args)]
struct Fmus {
    /// The plant FMU (default dist/em_actuator.fmu; with --fmi 3 dist/fmi3/em_actuator.fmu).
    #[arg(long, value_name = "FMU")]
    plant: Option<PathBuf>,
    /// The controller FMU (default dist/mes_controller.fmu; with --fmi 3 in dist/fmi3/).
    #[arg(long, value_name = "FMU")]
    controller: Option<PathBuf>,
}

impl Fmus {
    fn paths(&self) -> (PathBuf, PathBuf) {
        self.paths_of(2)
    }

    /// The FMUs given, else the project's of FMI version `fmi` (dist/ or dist/fmi3/).
    fn paths_of(&self, fmi: u32) -> (PathBuf, PathBuf) {
        let (p, c) = native::default_fmus_of(fmi);
        (
            self.plant.clone().unwrap_or(p),
            self.controller.clone().unwrap_or(c),
        )
    }
}

/// The Model Exchange solver's default rtol (the monolithic reference's).
const DEFAULT_RTOL: f64 = 1e-11;

#[derive(Args)]
struct Common {
    /// The scenario file.
    scenario: PathBuf,
    /// Override the number of cycles.
    #[arg(long)]
    cycles: Option<usize>,
    /// Override the communication step [s].
    #[arg(long)]
    step_size: Option<f64>,
    #[command(flatten)]
    fmus: Fmus,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Instantiate with loggingOn and echo the FMUs' messages to stderr.
    #[arg(long)]
    fmu_logging: bool,
    /// Output directory.
    #[arg(long)]
    out: Option<PathBuf>,
    /// The FMI interface: cs (Co-Simulation, the scenario's step and coupling) or me (Model
    /// Exchange: both FMUs' states integrated by one DOP853, the cycle end a time event).
    #[arg(long, default_value = "cs", value_parser = ["cs", "me"])]
    interface: String,
    /// Model Exchange: the solver's relative tolerance (absolute: 1e-3 of it).
    #[arg(long, default_value_t = DEFAULT_RTOL)]
    rtol: f64,
    /// The FMI version of the FMUs: 2 (dist/) or 3 (the FMI 3.0 FMUs of dist/fmi3/, `run`
    /// only; Co-Simulation with the held couplings only, FMI 3.0 has no
    /// fmi3SetInputDerivatives; Model Exchange with --interface me).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(2..=3))]
    fmi: u32,
    /// Override the scenario's coupling: derivatives, held or jacobi (FMI 3.0: held or jacobi).
    #[arg(long, value_parser = ["derivatives", "held", "jacobi"])]
    coupling: Option<String>,
    /// --fmi 3: the plant's cycle boundary through its input clock cycle_reset (Event Mode)
    /// instead of its Int32 cycle.
    #[arg(long)]
    plant_clock: bool,
    /// --fmi 3: the cycle boundary through clocks: the cycle counter FMU (cycle_counter.fmu
    /// beside the plant) in the loop, its output clock cycle_tick raising the input clocks
    /// cycle_reset of the plant and the controller (extends --plant-clock, which keeps the
    /// controller's Int32 cycle).
    #[arg(long)]
    clocks: bool,
}

impl Common {
    fn scenario(&self) -> Result<Scenario, String> {
        let mut sc = Scenario::load_with(&self.scenario, self.cycles, self.step_size)?;
        if let Some(coupling) = &self.coupling {
            sc.coupling = serde_json::from_value(serde_json::json!(coupling))
                .map_err(|e| format!("--coupling {coupling}: {e}"))?;
        }
        sc.check_parameters(
            &fmu_plant::Plant::INFO,
            &fmu_controller::Controller::INFO,
            &self.scenario.display().to_string(),
        )?;
        Ok(sc)
    }

    /// `--interface me` and `--rtol` where the command runs Co-Simulation only are refused, not
    /// ignored.
    fn co_simulation_only(&self, command: &str) -> Result<(), String> {
        if self.interface == "me" || self.rtol != DEFAULT_RTOL {
            return Err(format!(
                "{command} runs the FMUs as Co-Simulation only: --interface me and --rtol do not apply"
            ));
        }
        Ok(())
    }

    /// `--fmi 3` and `--plant-clock` where the command runs the FMI 2.0 FMUs only are
    /// refused, not ignored.
    fn fmi2_only(&self, command: &str) -> Result<(), String> {
        if self.fmi != 2 || self.plant_clock || self.clocks {
            return Err(format!(
                "{command} runs the FMI 2.0 FMUs only: --fmi 3, --plant-clock and --clocks are for `run`"
            ));
        }
        Ok(())
    }

    fn options(&self) -> Result<Options, String> {
        if self.interface == "cs" && self.rtol != DEFAULT_RTOL {
            return Err("--rtol is the Model Exchange solver's: it needs --interface me".into());
        }
        if self.fmu_logging {
            native::echo_fmu_messages(true);
        }
        Ok(Options {
            progress: !self.quiet,
            fmu_logging: self.fmu_logging,
            no_set_prior: true,
            model_exchange: (self.interface == "me").then(|| cosim::MeOptions {
                rtol: self.rtol,
                atol: self.rtol * 1e-3,
                ..cosim::MeOptions::default()
            }),
            fmi: self.fmi,
            plant_clock: self.plant_clock,
            clocks: self.clocks,
        })
    }

    fn out_dir(&self, default: &str) -> PathBuf {
        out_dir(self.out.as_deref(), default)
    }
}

/// `--out`, else `default` in the directory the command runs in (never the checkout's results/).
fn out_dir(out: Option<&Path>, default: &str) -> PathBuf {
    out.map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(default))
}

fn print_cycles(out: &RunOutput, n: usize) {
    let from = out.cycles.len().saturating_sub(n);
    for c in &out.cycles[from..] {
        println!(
            "cycle {}: Q = {}, K = ({}, {}, {}, {})",
            c.cycle,
            fmt_g(c.q, 6),
            fmt_g(c.k1, 5),
            fmt_g(c.k2, 5),
            fmt_g(c.k3, 5),
            fmt_g(c.k, 4)
        );
    }
}

fn cmd_run(common: &Common) -> Result<(), String> {
    let sc = common.scenario()?;
    let opts = common.options()?;
    // What FMI 3.0 cannot do is refused before anything is loaded.
    native::check_fmi(&sc, &opts).map_err(|e| format!("{}: {e}", common.scenario.display()))?;
    let (p, c) = common.fmus.paths_of(common.fmi);
    let (out, info) = native::run(&sc, &p, &c, &opts).map_err(|e| e.to_string())?;
    let dir = common.out_dir(&sc.name);
    native::write(&dir, &out, Some(&info)).map_err(|e| e.to_string())?;
    println!(
        "{}",
        serde_json::to_string_pretty(&out.timing).map_err(|e| e.to_string())?
    );
    print_cycles(&out, 3);
    println!("wrote {}", dir.display());
    Ok(())
}

fn cmd_branch(common: &Common, warmup: usize, specs: &[String]) -> Result<(), String> {
    common.co_simulation_only("branch")?;
    common.fmi2_only("branch")?;
    let sc = common.scenario()?;
    let variants = specs
        .iter()
        .map(|s| native::Variant::parse(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    let mut names: Vec<&str> = variants.iter().map(|v| v.name.as_str()).collect();
    names.sort();
    if names.windows(2).any(|w| w[0] == w[1]) || names.contains(&"warmup") {
        return Err("variant names must be distinct and not 'warmup'".into());
    }
    let (p, c) = common.fmus.paths();
    let plant = FmuLib::load(&p).map_err(|e| e.to_string())?;
    let controller = FmuLib::load(&c).map_err(|e| e.to_string())?;
    let b = native::branch_loaded(
        &plant,
        &controller,
        &sc,
        warmup,
        &variants,
        &common.options()?,
    )
    .map_err(|e| e.to_string())?;
    let info = native::FmuInfo::of(&plant, &controller);
    let dir = common.out_dir(&format!("{}-branch", sc.name));
    native::write(&dir.join("warmup"), &b.warmup, Some(&info)).map_err(|e| e.to_string())?;
    let mut rows = Vec::new();
    println!(
        "warm-up: {} cycles, Q = {} -> {}; both FMU states saved in {:.3} ms",
        warmup,
        fmt_g(b.warmup.cycles.first().map_or(f64::NAN, |c| c.q), 5),
        fmt_g(b.warmup.cycles.last().map_or(f64::NAN, |c| c.q), 5),
        1e3 * b.save_seconds
    );
    for ((v, out), restore) in b.variants.iter().zip(&b.restore_seconds) {
        native::write(&dir.join(&v.name), out, Some(&info)).map_err(|e| e.to_string())?;
        let q = out.q();
        println!(
            "variant {}: {} cycles at h = {} from the saved state (restored in {:.3} ms): Q = {}",
            v.name,
            v.cycles,
            fmt_g(out.scenario.step_size, 6),
            1e3 * restore,
            q.iter()
                .map(|x| fmt_g(*x, 5))
                .collect::<Vec<_>>()
                .join(", ")
        );
        rows.push(serde_json::json!({
            "name": v.name, "cycles": v.cycles, "step_size": out.scenario.step_size,
            "params": v.params.iter().map(|(f, n, x)| serde_json::json!({"fmu": f, "name": n, "value": x})).collect::<Vec<_>>(),
            "Q": q, "restore_seconds": restore, "loop_seconds": out.timing.loop_seconds,
        }));
    }
    let summary = serde_json::json!({
        "scenario": sc.name, "warmup_cycles": warmup,
        "warmup_Q": b.warmup.q(), "warmup_loop_seconds": b.warmup.timing.loop_seconds,
        "save_seconds": b.save_seconds, "variants": rows,
        "note": "Variants differ in further cycles, communication step and tunable parameters \
                 (set after the restore); the FMUs' fixed parameters cannot change after \
                 initialization.",
    });
    std::fs::write(
        dir.join("branch.json"),
        serde_json::to_string_pretty(&summary).unwrap() + "\n",
    )
    .map_err(|e| e.to_string())?;
    println!("wrote {}", dir.display());
    Ok(())
}

fn python(given: Option<&Path>) -> PathBuf {
    if let Some(p) = given {
        return p.to_path_buf();
    }
    let venv = tools::workspace_root().join(".venv/bin/python");
    if venv.exists() {
        venv
    } else {
        PathBuf::from("python3")
    }
}

#[allow(clippy::too_many_arguments)]
fn cmd_campaign(
    common: &Common,
    draws: usize,
    seed: u64,
    stiffness_rel: f64,
    damping_rel: f64,
    threads: Option<usize>,
    no_figure: bool,
    py: Option<&Path>,
) -> Result<(), String> {
    common.co_simulation_only("campaign")?;
    common.fmi2_only("campaign")?;
    let base = common.scenario()?;
    let (p, c) = common.fmus.paths();
    let dir = common.out_dir(&format!("{}-campaign", base.name));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cfg = campaign::Config {
        base,
        draws,
        seed,
        stiffness_rel,
        damping_rel,
        threads: threads.unwrap_or(cores),
        plant_fmu: p,
        controller_fmu: c,
        progress: !common.quiet,
        runs_dir: Some(dir.join("runs")),
    };
    let result = campaign::run(&cfg)?;
    let mut figure = None;
    if !no_figure {
        campaign::write(&dir, &result, None)?;
        let py = python(py);
        let status = Command::new(&py)
            .args(["-m", "em_mes.campaign_plot"])
            .arg(dir.join("campaign.csv"))
            .arg(dir.join("campaign.png"))
            .status();
        match status {
            Ok(s) if s.success() => figure = Some("campaign.png"),
            Ok(s) => eprintln!(
                "campaign: {} -m em_mes.campaign_plot failed ({s}); no figure",
                py.display()
            ),
            Err(e) => eprintln!("campaign: cannot run {}: {e}; no figure", py.display()),
        }
    }
    let agg = campaign::write(&dir, &result, figure)?;
    print!(
        "{}",
        std::fs::read_to_string(dir.join("campaign.md")).unwrap_or_default()
    );
    println!(
        "\n{} of {} draws ran; wrote {}",
        agg.draws_ok,
        result.draws,
        dir.display()
    );
    Ok(())
}

fn run_phase(
    exe: &Path,
    phase: &str,
    scenario: &Path,
    cycles: usize,
    h: f64,
    fmus: &(PathBuf, PathBuf),
) -> Result<PhaseResult, String> {
    let out = Command::new(exe)
        .args(["bench-phase", phase])
        .arg(scenario)
        .args(["--cycles", &cycles.to_string(), "--step-size", &py_repr(h)])
        .arg("--plant")
        .arg(&fmus.0)
        .arg("--controller")
        .arg(&fmus.1)
        .output()
        .map_err(|e| format!("{phase}: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "phase {phase} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| format!("phase {phase}: {e}"))
}

fn monolithic_default_rtol() -> f64 {
    fmu_controller::monolithic::Options::default().rtol
}

fn cmd_bench_phase(phase: &str, common: &Common) -> Result<(), String> {
    common.co_simulation_only("bench-phase (its phase names the interface)")?;
    common.fmi2_only("bench-phase")?;
    let sc = Scenario {
        record_every: 0,
        record_cycles: vec![],
        ..common.scenario()?
    };
    let (p, c) = common.fmus.paths();
    let r = match phase {
        "model" => bench::model(&sc),
        "instance" => bench::instance(&sc),
        "native" => bench::native(&sc, &p, &c),
        "native-me" => bench::native_me(&sc, &p, &c),
        "reference" => bench::reference(&sc, monolithic_default_rtol()),
        other if other.starts_with("reference:") => {
            let rtol: f64 = other["reference:".len()..]
                .parse()
                .map_err(|e| format!("phase {other}: {e}"))?;
            bench::reference(&sc, rtol)
        }
        other => return Err(format!("unknown phase {other}")),
    }
    .map_err(|e| e.to_string())?;
    println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
    Ok(())
}

struct BenchArgs<'a> {
    scenario: Option<&'a Path>,
    h: f64,
    cycles: usize,
    fmpy_cycles: usize,
    reference_cycles: usize,
    no_fmpy: bool,
    python: Option<&'a Path>,
    out: Option<&'a Path>,
    fmus: (PathBuf, PathBuf),
}

fn cmd_bench(a: &BenchArgs) -> Result<(), String> {
    let root = tools::workspace_root();
    let scenario = a
        .scenario
        .map(Path::to_path_buf)
        .unwrap_or_else(|| root.join("scenarios/paper.json"));
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut phases = Vec::new();
    for (phase, cycles) in [
        ("model", a.cycles),
        ("instance", a.cycles),
        ("native", a.cycles),
        ("native-me", a.reference_cycles),
        ("reference", a.reference_cycles),
    ] {
        eprintln!("bench: {phase}, {cycles} cycles at h = {}", fmt_g(a.h, 6));
        phases.push(run_phase(&exe, phase, &scenario, cycles, a.h, &a.fmus)?);
    }
    if !a.no_fmpy {
        eprintln!(
            "bench: fmpy master, {} cycles at h = {}",
            a.fmpy_cycles,
            fmt_g(a.h, 6)
        );
        let py = python(a.python);
        let out = Command::new(&py)
            .args(["-m", "em_mes.bench"])
            .arg(&scenario)
            .args([
                "--cycles",
                &a.fmpy_cycles.to_string(),
                "--step-size",
                &py_repr(a.h),
            ])
            .arg("--plant")
            .arg(&a.fmus.0)
            .arg("--controller")
            .arg(&a.fmus.1)
            .output()
            .map_err(|e| format!("{}: {e}", py.display()))?;
        if !out.status.success() {
            return Err(format!(
                "fmpy phase failed: {}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        let r: PhaseResult =
            serde_json::from_slice(&out.stdout).map_err(|e| format!("fmpy phase: {e}"))?;
        phases.push(r);
    }
    // The reference at equal accuracy: the loosest tolerance whose Q is as close to the
    // rtol-1e-11 reference's as the native master's.
    let q = |name: &str| phases.iter().find(|p| p.phase == name).map(|p| p.q.clone());
    if let (Some(q_native), Some(q_ref)) = (q("native"), q("reference")) {
        let target = bench::q_error(&q_native, &q_ref);
        for rtol in bench::RTOL_LADDER {
            let phase = format!("reference:{rtol:e}");
            let mut r = run_phase(&exe, &phase, &scenario, a.reference_cycles, a.h, &a.fmus)?;
            if bench::q_error(&r.q, &q_ref) <= target {
                eprintln!("bench: reference at equal accuracy: rtol {rtol:e}");
                r.phase = "reference-equal".into();
                phases.push(r);
                break;
            }
        }
    }
    let (md, json) = bench::report(&scenario, a.h, &phases);
    let dir = out_dir(a.out, "bench");
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("bench.md"), &md).map_err(|e| e.to_string())?;
    std::fs::write(
        dir.join("bench.json"),
        serde_json::to_string_pretty(&json).unwrap() + "\n",
    )
    .map_err(|e| e.to_string())?;
    print!("{md}");
    println!("wrote {}", dir.display());
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Cmd::Run { common } => cmd_run(common),
        Cmd::Branch {
            common,
            warmup,
            variants,
        } => cmd_branch(common, *warmup, variants),
        Cmd::Campaign {
            common,
            draws,
            seed,
            stiffness_rel,
            damping_rel,
            threads,
            no_figure,
            python,
        } => cmd_campaign(
            common,
            *draws,
            *seed,
            *stiffness_rel,
            *damping_rel,
            *threads,
            *no_figure,
            python.as_deref(),
        ),
        Cmd::Bench {
            scenario,
            step_size,
            cycles,
            fmpy_cycles,
            reference_cycles,
            no_fmpy,
            python,
            out,
            fmus,
        } => cmd_bench(&BenchArgs {
            scenario: scenario.as_deref(),
            h: *step_size,
            cycles: *cycles,
            fmpy_cycles: *fmpy_cycles,
            reference_cycles: reference_cycles.unwrap_or(*cycles),
            no_fmpy: *no_fmpy,
            python: python.as_deref(),
            out: out.as_deref(),
            fmus: fmus.paths(),
        }),
        Cmd::BenchPhase { phase, common } => cmd_bench_phase(phase, common),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("native-master: {e}");
            ExitCode::FAILURE
        }
    }
}
