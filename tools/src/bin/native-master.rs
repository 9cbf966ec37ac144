//! native-master: the fmpy master's loop (tools/master.py) in Rust, through the FMUs' C ABI.
//!
//!   native-master run SCENARIO.json [--out DIR] [--cycles N] [--step-size H]
//!   native-master branch SCENARIO.json --warmup W --variant NAME:cycles=N[,step_size=H]...
//!   native-master campaign SCENARIO.json [--draws N] [--seed S] [--threads T] ...
//!   native-master bench [SCENARIO.json] [--step-size H] [--cycles N] [--fmpy-cycles M] ...
//!
//! `native-master help` prints the options of every command.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use tools::bench::{self, PhaseResult};
use tools::campaign;
use tools::native::{self, fmt_g, load_scenario, py_repr, FmuLib, Options, RunOutput};

const USAGE: &str = "\
native-master: the Gauss-Seidel co-simulation of tools/master.py (same scenario files, same
outputs trace.csv, cycles.csv, run.json) through the FMUs' C ABI.

USAGE
  native-master run SCENARIO.json [COMMON] [--out DIR]
      One run, as `python tools/master.py SCENARIO.json`. Default DIR: results/native/<name>.

  native-master branch SCENARIO.json --warmup W --variant SPEC [--variant SPEC ...] [COMMON]
      [--out DIR]
      Warm up W cycles, save both FMUs' states (fmi2GetFMUstate), then run every variant from
      the restored states (fmi2SetFMUstate) without redoing the warm-up. SPEC is
      NAME:cycles=N[,step_size=H][,[plant.|controller.]PARAM=VALUE...]: further cycles, a
      communication step, and values of tunable parameters set after the restore (the
      controller's only tunable ones are K1_external..k_external, used with
      external_gains = true and applied from the next cycle start; the learning parameters
      are fixed). A fixed parameter is refused before the warm-up, with the FMU's list of
      tunable parameters.
      Writes DIR/warmup/ and DIR/NAME/ (trace.csv, cycles.csv, run.json) and DIR/branch.json.
      Default DIR: results/native/<name>-branch.

  native-master campaign SCENARIO.json [--draws N] [--seed S] [--stiffness-rel R]
      [--damping-rel R] [--threads T] [--no-figure] [--python PY] [COMMON] [--out DIR]
      N draws of (delta_stiffness, delta_damping), uniform in |dk| <= R_k k and
      |deta| <= R_eta eta (defaults R_k = 1e-3, R_eta = 1e-2, N = 8, S = 1, T = all cores),
      each a learning and a passive run; the controller's delta_*_max are set to the bounds.
      Writes campaign.csv, campaign.json, campaign.md and (through tools/campaign_plot.py)
      campaign.png, and runs/<run>/cycles.csv. Default DIR: results/native/<name>-campaign.

  native-master bench [SCENARIO.json] [--step-size H] [--cycles N] [--fmpy-cycles M]
      [--reference-cycles R] [--no-fmpy] [--python PY] [--out DIR]
      Wall time per cycle of the monolithic floor (model structs, no FMI), the FMI layer
      without C ABI, the native master, the fmpy master and the adaptive reference, each in a
      child process of its own (peak memory VmHWM / ru_maxrss per phase). Defaults:
      scenarios/paper.json, H = 1e-5, N = 3, M = 1, R = 1. Default DIR: results/native/bench.

COMMON
  --cycles N          override the number of cycles
  --step-size H       override the communication step [s]
  --plant FMU         plant FMU (default dist/em_actuator.fmu)
  --controller FMU    controller FMU (default dist/mes_controller.fmu)
  --quiet             no progress bar
  --fmu-logging       instantiate with loggingOn and echo the FMUs' messages to stderr
";

struct Args {
    positional: Vec<String>,
    opts: Vec<(String, Option<String>)>,
}

const FLAGS: &[&str] = &["--quiet", "--fmu-logging", "--no-figure", "--no-fmpy"];

impl Args {
    fn parse(args: &[String]) -> Result<Args, String> {
        let mut positional = Vec::new();
        let mut opts = Vec::new();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            if let Some(stripped) = a.strip_prefix("--") {
                if let Some((k, v)) = stripped.split_once('=') {
                    opts.push((format!("--{k}"), Some(v.to_string())));
                } else if FLAGS.contains(&a.as_str()) {
                    opts.push((a.clone(), None));
                } else {
                    let v = it.next().ok_or(format!("{a} needs a value"))?;
                    opts.push((a.clone(), Some(v.clone())));
                }
            } else {
                positional.push(a.clone());
            }
        }
        Ok(Args { positional, opts })
    }

    fn check(&self, known: &[&str]) -> Result<(), String> {
        for (k, _) in &self.opts {
            if !known.contains(&k.as_str()) {
                return Err(format!("unknown option {k} (see `native-master help`)"));
            }
        }
        Ok(())
    }

    fn flag(&self, name: &str) -> bool {
        self.opts.iter().any(|(k, _)| k == name)
    }

    fn value(&self, name: &str) -> Option<&str> {
        self.opts
            .iter()
            .rev()
            .find(|(k, _)| k == name)
            .and_then(|(_, v)| v.as_deref())
    }

    fn values(&self, name: &str) -> Vec<&str> {
        self.opts
            .iter()
            .filter(|(k, _)| k == name)
            .filter_map(|(_, v)| v.as_deref())
            .collect()
    }

    fn parsed<T: std::str::FromStr>(&self, name: &str) -> Result<Option<T>, String> {
        match self.value(name) {
            None => Ok(None),
            Some(v) => v
                .parse()
                .map(Some)
                .map_err(|_| format!("{name}: bad value '{v}'")),
        }
    }

    fn scenario_path(&self) -> Result<PathBuf, String> {
        match self.positional.as_slice() {
            [p] => Ok(PathBuf::from(p)),
            [] => Err("missing SCENARIO.json (see `native-master help`)".into()),
            _ => Err(format!(
                "expected one SCENARIO.json, got {:?}",
                self.positional
            )),
        }
    }
}

const COMMON: &[&str] = &[
    "--cycles",
    "--step-size",
    "--plant",
    "--controller",
    "--quiet",
    "--fmu-logging",
    "--out",
];

fn fmus(args: &Args) -> (PathBuf, PathBuf) {
    let (p, c) = native::default_fmus();
    (
        args.value("--plant").map(PathBuf::from).unwrap_or(p),
        args.value("--controller").map(PathBuf::from).unwrap_or(c),
    )
}

fn options(args: &Args) -> Options {
    if args.flag("--fmu-logging") {
        native::echo_fmu_messages(true);
    }
    Options {
        progress: !args.flag("--quiet"),
        fmu_logging: args.flag("--fmu-logging"),
        no_set_prior: true,
    }
}

fn out_dir(args: &Args, default: &str) -> PathBuf {
    args.value("--out").map(PathBuf::from).unwrap_or_else(|| {
        tools::workspace_root()
            .join("results")
            .join("native")
            .join(default)
    })
}

fn print_cycles(out: &RunOutput, n: usize) {
    let from = out.cycles.len().saturating_sub(n);
    for c in &out.cycles[from..] {
        println!(
            "cycle {}: Q = {}, K = ({}, {}, {}, {})",
            c.cycle,
            fmt_g(c.q, 6),
            fmt_g(c.gains[0], 5),
            fmt_g(c.gains[1], 5),
            fmt_g(c.gains[2], 5),
            fmt_g(c.gains[3], 4)
        );
    }
}

fn cmd_run(args: &Args) -> Result<(), String> {
    args.check(COMMON)?;
    let sc = load_scenario(
        &args.scenario_path()?,
        args.parsed("--cycles")?,
        args.parsed("--step-size")?,
    )
    .map_err(|e| e.to_string())?;
    let (p, c) = fmus(args);
    let (out, info) = native::run(&sc, &p, &c, &options(args)).map_err(|e| e.to_string())?;
    let dir = out_dir(args, &sc.name);
    native::write(&dir, &out, Some(&info)).map_err(|e| e.to_string())?;
    println!(
        "{}",
        serde_json::to_string_pretty(&out.timing).map_err(|e| e.to_string())?
    );
    print_cycles(&out, 3);
    println!("wrote {}", dir.display());
    Ok(())
}

fn cmd_branch(args: &Args) -> Result<(), String> {
    let mut known = COMMON.to_vec();
    known.extend(["--warmup", "--variant"]);
    args.check(&known)?;
    let sc = load_scenario(
        &args.scenario_path()?,
        args.parsed("--cycles")?,
        args.parsed("--step-size")?,
    )
    .map_err(|e| e.to_string())?;
    let warmup: usize = args
        .parsed("--warmup")?
        .ok_or("branch needs --warmup W (cycles before the FMU states are saved)")?;
    let variants = args
        .values("--variant")
        .iter()
        .map(|s| native::Variant::parse(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    if variants.is_empty() {
        return Err("branch needs at least one --variant NAME:cycles=N[,step_size=H]".into());
    }
    let mut names: Vec<&str> = variants.iter().map(|v| v.name.as_str()).collect();
    names.sort();
    if names.windows(2).any(|w| w[0] == w[1]) || names.contains(&"warmup") {
        return Err("variant names must be distinct and not 'warmup'".into());
    }
    let (p, c) = fmus(args);
    let plant = FmuLib::load(&p).map_err(|e| e.to_string())?;
    let controller = FmuLib::load(&c).map_err(|e| e.to_string())?;
    let opts = options(args);
    let b = native::branch_loaded(&plant, &controller, &sc, warmup, &variants, &opts)
        .map_err(|e| e.to_string())?;
    let info = native::FmuInfo::of(&plant, &controller);
    let dir = out_dir(args, &format!("{}-branch", sc.name));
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

fn python(args: &Args) -> PathBuf {
    if let Some(p) = args.value("--python") {
        return PathBuf::from(p);
    }
    let root = tools::workspace_root();
    for p in [
        root.join(".venv/bin/python"),
        PathBuf::from("/tmp/venvprobe/bin/python"),
    ] {
        if p.exists() {
            return p;
        }
    }
    PathBuf::from("python3")
}

fn cmd_campaign(args: &Args) -> Result<(), String> {
    let mut known = COMMON.to_vec();
    known.extend([
        "--draws",
        "--seed",
        "--stiffness-rel",
        "--damping-rel",
        "--threads",
        "--no-figure",
        "--python",
    ]);
    args.check(&known)?;
    let base = load_scenario(
        &args.scenario_path()?,
        args.parsed("--cycles")?,
        args.parsed("--step-size")?,
    )
    .map_err(|e| e.to_string())?;
    let (p, c) = fmus(args);
    let dir = out_dir(args, &format!("{}-campaign", base.name));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let cfg = campaign::Config {
        base,
        draws: args.parsed("--draws")?.unwrap_or(8),
        seed: args.parsed("--seed")?.unwrap_or(1),
        stiffness_rel: args.parsed("--stiffness-rel")?.unwrap_or(1e-3),
        damping_rel: args.parsed("--damping-rel")?.unwrap_or(1e-2),
        threads: args.parsed("--threads")?.unwrap_or(cores),
        plant_fmu: p,
        controller_fmu: c,
        progress: !args.flag("--quiet"),
        runs_dir: Some(dir.join("runs")),
    };
    let result = campaign::run(&cfg)?;
    let mut figure = None;
    if !args.flag("--no-figure") {
        campaign::write(&dir, &result, None)?;
        let script = tools::workspace_root().join("tools/campaign_plot.py");
        let py = python(args);
        let status = Command::new(&py)
            .arg(&script)
            .arg(dir.join("campaign.csv"))
            .arg(dir.join("campaign.png"))
            .status();
        match status {
            Ok(s) if s.success() => figure = Some("campaign.png"),
            Ok(s) => eprintln!(
                "campaign: {} {} failed ({s}); no figure",
                py.display(),
                script.display()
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

fn cmd_bench_phase(args: &Args) -> Result<(), String> {
    args.check(COMMON)?;
    let [phase, scenario] = args.positional.as_slice() else {
        return Err("bench-phase PHASE SCENARIO.json --cycles N --step-size H".into());
    };
    let sc = load_scenario(
        Path::new(scenario),
        args.parsed("--cycles")?,
        args.parsed("--step-size")?,
    )
    .map_err(|e| e.to_string())?;
    let sc = tools::scenario::Scenario {
        record_every: 0,
        record_cycles: vec![],
        ..sc
    };
    let (p, c) = fmus(args);
    let r = match phase.as_str() {
        "model" => bench::model(&sc)?,
        "instance" => bench::instance(&sc)?,
        "native" => bench::native(&sc, &p, &c)?,
        "reference" => bench::reference(&sc)?,
        other => return Err(format!("unknown phase {other}")),
    };
    println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
    Ok(())
}

fn mib(kib: Option<u64>) -> String {
    kib.map_or("-".into(), |k| format!("{:.1}", k as f64 / 1024.0))
}

fn cmd_bench(args: &Args) -> Result<(), String> {
    args.check(&[
        "--step-size",
        "--cycles",
        "--fmpy-cycles",
        "--reference-cycles",
        "--no-fmpy",
        "--python",
        "--out",
        "--plant",
        "--controller",
    ])?;
    let root = tools::workspace_root();
    let scenario = match args.positional.as_slice() {
        [] => root.join("scenarios/paper.json"),
        [p] => PathBuf::from(p),
        _ => return Err("bench takes at most one SCENARIO.json".into()),
    };
    let h: f64 = args.parsed("--step-size")?.unwrap_or(1e-5);
    let n: usize = args.parsed("--cycles")?.unwrap_or(3);
    let n_fmpy: usize = args.parsed("--fmpy-cycles")?.unwrap_or(1);
    let n_ref: usize = args.parsed("--reference-cycles")?.unwrap_or(1);
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let fm = fmus(args);
    let mut phases = Vec::new();
    for (phase, cycles) in [
        ("model", n),
        ("instance", n),
        ("native", n),
        ("reference", n_ref),
    ] {
        eprintln!("bench: {phase}, {cycles} cycles at h = {}", fmt_g(h, 6));
        phases.push(run_phase(&exe, phase, &scenario, cycles, h, &fm)?);
    }
    if !args.flag("--no-fmpy") {
        eprintln!("bench: fmpy master, {n_fmpy} cycles at h = {}", fmt_g(h, 6));
        let py = python(args);
        let out = Command::new(&py)
            .arg(root.join("tools/bench_fmpy.py"))
            .arg(&scenario)
            .args(["--cycles", &n_fmpy.to_string(), "--step-size", &py_repr(h)])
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
    let get = |name: &str| phases.iter().find(|p| p.phase == name);
    let per = |name: &str| get(name).map(|p| p.seconds_per_cycle);
    let ratio = |a: &str, b: &str| match (per(a), per(b)) {
        (Some(x), Some(y)) => Some(x / y),
        _ => None,
    };
    let native_over_model = ratio("native", "model");
    let native_over_instance = ratio("native", "instance");
    let instance_over_model = ratio("instance", "model");
    let fmpy_over_native = ratio("fmpy", "native");
    // The same cycles in the same order: the cost per cycle must agree bit for bit between the
    // floor, the FMI layer, the native master and the fmpy master.
    let q_native = get("native").map(|p| p.q.clone()).unwrap_or_default();
    let q_agree: Vec<(String, bool)> = phases
        .iter()
        .filter(|p| p.phase != "reference" && p.phase != "native")
        .map(|p| {
            let k = p.q.len().min(q_native.len());
            (p.phase.clone(), p.q[..k] == q_native[..k])
        })
        .collect();
    let mut md = format!(
        "# Benchmark: wall time per cycle at h = {} s\n\nScenario `{}` ({} macro steps per cycle), \
         learning on; each phase in its own process, loop time only (setup excluded), no trace \
         recorded. Machine: {} cores.\n\n\
         | phase | what runs | cycles | s per cycle | µs per macro step | peak RSS [MiB] | Q(1) |\n\
         |---|---|---|---|---|---|---|\n",
        fmt_g(h, 6),
        scenario.display(),
        phases.first().map_or(0, |p| p.macro_steps / p.cycles.max(1) as u64),
        std::thread::available_parallelism().map_or(1, |n| n.get()),
    );
    let what = |p: &str| match p {
        "model" => "monolithic floor: Plant/Controller model structs in one Rust loop, no FMI",
        "instance" => "fmi2_slave::Instance (FMI layer in safe Rust), no C ABI",
        "native" => "native master through the FMUs' C ABI (fmi crate import, raw binding)",
        "fmpy" => "fmpy master (tools/master.py, ctypes, preallocated arrays)",
        "reference" => "adaptive continuous-time reference monolithic::run (Dop853, rtol 1e-11)",
        _ => "",
    };
    for p in &phases {
        md += &format!(
            "| {} | {} | {} | {:.4} | {} | {} | {} |\n",
            p.phase,
            what(&p.phase),
            p.cycles,
            p.seconds_per_cycle,
            if p.phase == "reference" {
                "-".to_string()
            } else {
                format!("{:.3}", p.us_per_macro_step)
            },
            mib(p.peak_rss_kib),
            p.q.first().map_or("-".into(), |q| fmt_g(*q, 8)),
        );
    }
    let r = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.2}"));
    md += &format!(
        "\nRatios (per cycle): native / monolithic floor = {} (target ≤ 2), native / FMI layer = {}, \
         FMI layer / floor = {}, fmpy / native = {} (target ≥ 20).\n\n\
         Q per cycle bit-identical to the native master's: {}.\n",
        r(native_over_model),
        r(native_over_instance),
        r(instance_over_model),
        r(fmpy_over_native),
        q_agree
            .iter()
            .map(|(p, ok)| format!("{p} {}", if *ok { "yes" } else { "NO" }))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let json = serde_json::json!({
        "scenario": scenario.display().to_string(), "step_size": h, "phases": phases,
        "ratios": {
            "native_over_model": native_over_model, "native_over_instance": native_over_instance,
            "instance_over_model": instance_over_model, "fmpy_over_native": fmpy_over_native,
        },
        "q_bit_identical_to_native": q_agree.iter().map(|(p, ok)| (p.clone(), *ok)).collect::<std::collections::BTreeMap<_, _>>(),
    });
    let dir = out_dir(args, "bench");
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
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let Some((cmd, rest)) = argv.split_first() else {
        eprint!("{USAGE}");
        return ExitCode::FAILURE;
    };
    let result = Args::parse(rest).and_then(|args| match cmd.as_str() {
        "run" => cmd_run(&args),
        "branch" => cmd_branch(&args),
        "campaign" => cmd_campaign(&args),
        "bench" => cmd_bench(&args),
        "bench-phase" => cmd_bench_phase(&args),
        "help" | "--help" | "-h" => {
            print!("{USAGE}");
            Ok(())
        }
        other => Err(format!(
            "unknown command '{other}' (run, branch, campaign, bench, help)"
        )),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("native-master: {e}");
            ExitCode::FAILURE
        }
    }
}
