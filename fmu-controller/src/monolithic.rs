//! The monolithic continuous-time reference: plant (eq. `nonlin_model`) and controller
//! (eq. `example_u`) as one ODE, integrated by an adaptive 8th-order Dormand–Prince method at
//! a tight tolerance, with the same cycle-to-cycle learning as the FMU ([`Learner`]). No FMI,
//! no sampling: the continuous loop the co-simulation approximates.

use fmu_plant::physics::{Params, State};
use ode_solvers::{Dop853, OutputType};

use crate::continuous::{ContinuousLoop, Y};
use crate::cost::CostKind;
use crate::gains::Gains;
use crate::law::tracking_error;
use crate::learner::Learner;
use crate::settings::Settings;

#[derive(Clone, Copy, Debug)]
pub struct Options {
    pub rtol: f64,
    pub atol: f64,
    /// Record the trajectory every `output_dt` seconds (None: only the cycle ends).
    pub output_dt: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rtol: 1e-11,
            atol: 1e-14,
            output_dt: None,
        }
    }
}

/// One recorded instant of a cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time since the cycle start [s]
    pub t: f64,
    pub x: f64,
    pub v: f64,
    pub acc: f64,
    pub i: f64,
    pub u: f64,
    pub x_ref: f64,
    pub v_ref: f64,
}

#[derive(Clone, Debug)]
pub struct CycleResult {
    /// The gains the cycle ran with.
    pub gains: Gains,
    /// The cost of the cycle.
    pub q: f64,
    /// The tracking error at the cycle end.
    pub z_end: [f64; 3],
    pub trace: Vec<Sample>,
    pub steps: u32,
}

/// Run `cycles` cycles of the continuous loop from the reset state `start` (the true plant
/// `plant`), learning between cycles exactly as the controller FMU does.
pub fn run(
    plant: &Params,
    start: &State,
    settings: &Settings,
    cycles: usize,
    opts: &Options,
) -> Result<Vec<CycleResult>, String> {
    let tf = settings.reference.cycle_time;
    let mut learner = Learner::new(settings, 0.0)?;
    learner.set_reset(start.x, start.v);
    let mut results = Vec::with_capacity(cycles);
    let sys_for = |learner: &Learner| {
        ContinuousLoop::new(
            plant,
            &settings.model,
            &settings.reference,
            *learner.gains(),
            learner.p(),
            settings.cost,
        )
    };
    for cycle in 0..cycles {
        let y0 = Y::new(start.x, start.v, start.i, 0.0, 0.0);
        let integrate = |out: OutputType, dx: f64| -> Result<(Vec<f64>, Vec<Y>, u32), String> {
            let sys = sys_for(&learner);
            let mut solver = Dop853::from_param(
                sys,
                0.0,
                tf,
                dx,
                y0,
                opts.rtol,
                opts.atol,
                0.9,
                0.0,
                0.333,
                6.0,
                1e-3,
                0.0,
                50_000_000,
                u32::MAX,
                out,
            );
            let stats = solver
                .integrate()
                .map_err(|e| format!("cycle {}: integration failed: {e:?}", cycle + 1))?;
            Ok((
                solver.x_out().clone(),
                solver.y_out().clone(),
                stats.accepted_steps,
            ))
        };
        // The end state from a sparse run: ode_solvers' dense output is wrong at x_end.
        let (ts, ys, steps) = integrate(OutputType::Sparse, tf)?;
        let y_end = *ys.last().ok_or("no output")?;
        if (ts.last().copied().unwrap_or(0.0) - tf).abs() > 1e-12 * tf {
            return Err(format!(
                "cycle {}: the solver stopped at t = {:?}",
                cycle + 1,
                ts.last()
            ));
        }
        let sys = sys_for(&learner);
        let m_end = sys.measurement(&y_end);
        let z = tracking_error(&m_end, &settings.reference.at(tf));
        let q = match settings.cost.kind {
            CostKind::Terminal => settings.cost.quadratic(&z),
            CostKind::Integral => y_end[3],
        };
        let mut trace = Vec::new();
        if let Some(dt) = opts.output_dt {
            let (ts, ys, _) = integrate(OutputType::Dense, dt)?;
            let points = ts
                .iter()
                .zip(&ys)
                .filter(|(&t, _)| t < tf - 0.5 * dt)
                .map(|(&t, y)| (t, *y));
            for (t, y) in points.chain(std::iter::once((tf, y_end))) {
                let m = sys.measurement(&y);
                let r = settings.reference.at(t);
                trace.push(Sample {
                    t,
                    x: m.x,
                    v: m.v,
                    acc: m.acc,
                    i: m.i,
                    u: sys.voltage(t, &m),
                    x_ref: r.x,
                    v_ref: r.v,
                });
            }
        }
        results.push(CycleResult {
            gains: *learner.gains(),
            q,
            z_end: z.into(),
            trace,
            steps,
        });
        learner
            .finish_cycle(settings, (cycle + 1) as f64 * tf, q, None)
            .map_err(|e| e.to_string())?;
    }
    Ok(results)
}
