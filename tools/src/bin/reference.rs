//! reference: the monolithic continuous-time loop (no FMI) for a scenario file, written in the
//! fmpy master's formats so the two can be compared.
//!
//!   reference SCENARIO.json OUT_DIR [--output-dt SECONDS] [--rtol R]

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use fmi2_slave::Model;
use fmu_controller::{monolithic, settings_from, Controller};
use fmu_plant::{params_from, physics::State, vr as pvr, Plant};
use tools::scenario::{apply, Scenario};

fn run(args: &[String]) -> Result<(), String> {
    let [scenario, out, rest @ ..] = args else {
        return Err(
            "usage: reference SCENARIO.json OUT_DIR [--output-dt SECONDS] [--rtol R]".into(),
        );
    };
    let mut output_dt = None;
    let mut opts = monolithic::Options::default();
    let mut it = rest.iter();
    while let Some(flag) = it.next() {
        let value = it.next().ok_or(format!("{flag} needs a value"))?;
        let x: f64 = value
            .parse()
            .map_err(|_| format!("{flag}: '{value}' is not a number"))?;
        match flag.as_str() {
            "--output-dt" => output_dt = Some(x),
            "--rtol" => opts.rtol = x,
            _ => return Err(format!("unknown option {flag}")),
        }
    }
    opts.output_dt = output_dt;
    let sc = Scenario::load(&PathBuf::from(scenario))?;
    let pv = apply(&Plant::INFO, &sc.plant)?;
    let cv = apply(&Controller::INFO, &sc.controller)?;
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
    let settings = settings_from(&cv)?;
    let t0 = std::time::Instant::now();
    let cycles = monolithic::run(&params, &start, &settings, sc.cycles, &opts)?;
    let elapsed = t0.elapsed().as_secs_f64();
    let out = PathBuf::from(out);
    std::fs::create_dir_all(&out).map_err(|e| e.to_string())?;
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

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("reference: {e}");
            ExitCode::FAILURE
        }
    }
}
