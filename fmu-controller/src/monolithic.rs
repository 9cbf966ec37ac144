//! The monolithic continuous-time reference: plant (eq. `nonlin_model`) and controller
//! (eq. `example_u`) as one ODE, integrated by an adaptive 8th-order Dormand–Prince method at
//! a tight tolerance, with the same cycle-to-cycle learning as the FMU ([`Learner`]). No FMI,
//! no sampling: the continuous loop the co-simulation approximates.

use fmu_plant::physics::{Params, State};
use nalgebra::Matrix3;
use ode_solvers::{Dop853, OutputType, System, Vector5};

use crate::cost::CostKind;
use crate::gains::Gains;
use crate::law::{tracking_error, Measurement, NominalModel};
use crate::learner::Learner;
use crate::reference::Reference;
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

struct Loop<'a> {
    plant: &'a Params,
    model: &'a NominalModel,
    reference: &'a Reference,
    gains: Gains,
    p: Matrix3<f64>,
    cost: crate::cost::Cost,
}

/// The state of the ODE: x, v, i, the integral cost so far and the time τ since the cycle
/// start. τ is a state (τ' = 1) so that the system is autonomous: ode_solvers 0.6's DOP853 has
/// the wrong node c12 = 0 (instead of 1; srenevey/ode-solvers PR #42), which evaluates stage 12
/// at the step start and makes the method first order in an explicit time argument. Every
/// explicit RK method integrates τ' = 1 exactly, so the stages see τ at their correct nodes.
type Y = Vector5<f64>;

impl Loop<'_> {
    fn measurement(&self, y: &Y) -> Measurement {
        let s = State {
            x: y[0],
            v: y[1],
            i: y[2],
        };
        Measurement {
            x: s.x,
            v: s.v,
            acc: self.plant.acceleration(&s),
            i: s.i,
        }
    }

    fn voltage(&self, t: f64, m: &Measurement) -> f64 {
        self.model
            .control(m, &self.reference.at(t), &self.gains, &self.p)
            .unwrap_or(f64::NAN)
    }
}

impl System<f64, Y> for Loop<'_> {
    fn system(&self, _t: f64, y: &Y, dy: &mut Y) {
        // The cycle is [0, tf]: the integrated τ may end a few ulp past tf, where the reference
        // is held (zero jerk) instead of the polynomial's end value.
        let t = y[4].min(self.reference.cycle_time);
        let m = self.measurement(y);
        let u = self.voltage(t, &m);
        let s = State {
            x: y[0],
            v: y[1],
            i: y[2],
        };
        let d = self.plant.derivatives(&s, u);
        let z = tracking_error(&m, &self.reference.at(t));
        *dy = Y::new(d.x, d.v, d.i, self.cost.rate(&z, u), 1.0);
    }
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
    let mut learner = Learner::new(*settings, 0.0)?;
    learner.set_reset(start.x, start.v);
    let mut results = Vec::with_capacity(cycles);
    let sys_for = |learner: &Learner| Loop {
        plant,
        model: &settings.model,
        reference: &settings.reference,
        gains: *learner.gains(),
        p: learner.p(),
        cost: settings.cost,
    };
    for cycle in 0..cycles {
        let y0 = Y::new(start.x, start.v, start.i, 0.0, 0.0);
        let integrate = |out: OutputType, dx: f64| -> Result<(Vec<f64>, Vec<Y>, u32), String> {
            let sys = Loop {
                ..sys_for(&learner)
            };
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
            .finish_cycle((cycle + 1) as f64 * tf, q, None)
            .map_err(|e| e.to_string())?;
    }
    Ok(results)
}

/// The extremes of one predicted cycle (the safeguard's envelope check).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Extremes {
    /// The smallest air gap b + x [m].
    pub min_gap: f64,
    /// The largest |i| [A].
    pub max_current: f64,
}

/// The envelope's predictions: the solver's largest step [s] (its dense output samples every
/// millisecond): ten times the reference's, so that a predicted cycle costs about a tenth.
const ENVELOPE_MAX_STEP: f64 = 1e-2;

/// One cycle of the continuous loop with `gains` on the plant `plant` from `start`, sampled
/// every millisecond (dense output): the smallest gap and the largest current.
/// `Err` if the loop leaves the model's domain on the way (the gap closes, the law fails).
pub fn cycle_extremes(
    plant: &Params,
    start: &State,
    model: &NominalModel,
    reference: &Reference,
    gains: &Gains,
    rtol: f64,
) -> Result<Extremes, String> {
    let p = crate::gains::lyapunov_p(gains).ok_or("no Lyapunov matrix for the gains")?;
    let sys = Loop {
        plant,
        model,
        reference,
        gains: *gains,
        p,
        cost: crate::cost::Cost {
            kind: CostKind::Terminal,
            weights: [0.0; 3],
            control_weight: 0.0,
            scale: 1.0,
        },
    };
    let tf = reference.cycle_time;
    let y0 = Y::new(start.x, start.v, start.i, 0.0, 0.0);
    let mut solver = Dop853::from_param(
        sys,
        0.0,
        tf,
        1e-3,
        y0,
        rtol,
        1e-12,
        0.9,
        0.0,
        0.333,
        6.0,
        ENVELOPE_MAX_STEP,
        0.0,
        1_000_000,
        u32::MAX,
        OutputType::Dense,
    );
    solver
        .integrate()
        .map_err(|e| format!("the predicted cycle fails: {e:?}"))?;
    let mut ex = Extremes {
        min_gap: f64::INFINITY,
        max_current: 0.0,
    };
    for y in solver.y_out() {
        if !(y[0].is_finite() && y[2].is_finite()) {
            return Err("the predicted cycle leaves the finite numbers".into());
        }
        ex.min_gap = ex.min_gap.min(plant.coil_b + y[0]);
        ex.max_current = ex.max_current.max(y[2].abs());
    }
    let end = solver.x_out().last().copied().unwrap_or(0.0);
    if (end - tf).abs() > 1e-9 * tf {
        return Err(format!("the predicted cycle stops at t = {end} s"));
    }
    Ok(ex)
}
