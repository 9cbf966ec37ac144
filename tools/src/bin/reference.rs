//! reference: the monolithic continuous-time loop (no FMI) for a scenario file, written in the
//! fmpy master's formats so the two can be compared.
//!
//!   reference SCENARIO.json OUT_DIR [--output-dt SECONDS] [--rtol R]
//!   reference SCENARIO.json --gains FILE [--rtol R]
//!
//! With `--gains`, FILE (or `-`: stdin) holds one gain vector "K1 K2 K3 k" per line, and for
//! each the cost Q of one cycle of the scenario with those gains and no learning is printed on
//! its own line (`inf` where the cycle leaves the model's domain or the gains have no
//! Lyapunov matrix): the batch evaluator of `em-mes optimum`'s global search.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use cosim::Scenario;
use fmi2_slave::Model;
use fmu_controller::monolithic;

/// The monolithic continuous-time loop (no FMI) for a scenario file, written in the fmpy
/// master's formats so the two can be compared.
#[derive(Parser)]
#[command(name = "reference")]
struct Args {
    /// The scenario file.
    scenario: PathBuf,
    /// Where cycles.csv (and trace.csv with --output-dt) go.
    #[arg(required_unless_present = "gains")]
    out: Option<PathBuf>,
    /// One cycle per gain vector of FILE ("K1 K2 K3 k" per line, `-` for stdin), learning
    /// off: print each cycle's Q.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["out", "output_dt"])]
    gains: Option<PathBuf>,
    /// Record the trajectory every SECONDS.
    #[arg(long, value_name = "SECONDS")]
    output_dt: Option<f64>,
    /// Relative tolerance of the Dop853 integration.
    #[arg(long)]
    rtol: Option<f64>,
}

fn run(args: &Args) -> Result<(), String> {
    let mut opts = monolithic::Options::default();
    if let Some(r) = args.rtol {
        opts.rtol = r;
    }
    let output_dt = args.output_dt;
    opts.output_dt = output_dt;
    let sc = Scenario::load(&args.scenario)?;
    sc.check_parameters(
        &fmu_plant::Plant::INFO,
        &fmu_controller::Controller::INFO,
        &args.scenario.display().to_string(),
    )?;
    if let Some(file) = &args.gains {
        return costs_of_gains(&sc, file, &opts);
    }
    let (params, start, settings) = tools::reference_setup(&sc)?;
    let t0 = std::time::Instant::now();
    let cycles = monolithic::run(&params, &start, &settings, sc.cycles, &opts)?;
    let elapsed = t0.elapsed().as_secs_f64();
    let out = args.out.as_ref().ok_or("no output directory")?;
    std::fs::create_dir_all(out).map_err(|e| e.to_string())?;
    let mut f = std::fs::File::create(out.join("cycles.csv")).map_err(|e| e.to_string())?;
    writeln!(f, "cycle,K1,K2,K3,k,Q,z1_end,z2_end,z3_end,steps").map_err(|e| e.to_string())?;
    for (n, c) in cycles.iter().enumerate() {
        let g = c.gains;
        writeln!(
            f,
            "{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{}",
            n + 1,
            g.k1,
            g.k2,
            g.k3,
            g.k,
            c.q,
            c.z_end[0],
            c.z_end[1],
            c.z_end[2],
            c.steps
        )
        .map_err(|e| e.to_string())?;
    }
    if output_dt.is_some() {
        let tf = settings.reference.cycle_time;
        let mut f = std::fs::File::create(out.join("trace.csv")).map_err(|e| e.to_string())?;
        writeln!(f, "t,cycle,x,v,acc,i,u,x_ref,v_ref").map_err(|e| e.to_string())?;
        for (n, c) in cycles.iter().enumerate() {
            for s in &c.trace {
                writeln!(
                    f,
                    "{:?},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?}",
                    n as f64 * tf + s.t,
                    n + 1,
                    s.x,
                    s.v,
                    s.acc,
                    s.i,
                    s.u,
                    s.x_ref,
                    s.v_ref
                )
                .map_err(|e| e.to_string())?;
            }
        }
    }
    println!(
        "{} cycles in {elapsed:.3} s; Q = {:?}",
        cycles.len(),
        cycles.iter().map(|c| c.q).collect::<Vec<_>>()
    );
    Ok(())
}

/// `--gains`: Q of one learning-free cycle per gain vector of `file`, one per line.
fn costs_of_gains(
    sc: &Scenario,
    file: &std::path::Path,
    opts: &monolithic::Options,
) -> Result<(), String> {
    use cosim::Value;
    let text = if file.as_os_str() == "-" {
        std::io::read_to_string(std::io::stdin()).map_err(|e| format!("stdin: {e}"))?
    } else {
        std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?
    };
    let mut out = String::new();
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let g: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{}:{}: {e}", file.display(), n + 1))?;
        if g.len() != 4 || !g.iter().all(|x| x.is_finite()) {
            return Err(format!(
                "{}:{}: expected four finite numbers K1 K2 K3 k, got {line:?}",
                file.display(),
                n + 1
            ));
        }
        let mut one = sc.clone();
        for (name, x) in ["K1_nominal", "K2_nominal", "K3_nominal", "k_nominal"]
            .iter()
            .zip(&g)
        {
            one.controller.insert(name.to_string(), Value::Number(*x));
        }
        one.controller.insert("learning".into(), Value::Bool(false));
        let q = tools::reference_setup(&one)
            .and_then(|(p, s, set)| monolithic::run(&p, &s, &set, 1, opts))
            .ok()
            .and_then(|c| c.first().map(|c| c.q))
            .filter(|q| q.is_finite())
            .unwrap_or(f64::INFINITY);
        out.push_str(&format!("{q:?}\n"));
    }
    print!("{out}");
    Ok(())
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("reference: {e}");
            ExitCode::FAILURE
        }
    }
}
