//! The continuous closed loop: plant (eq. `nonlin_model`) and controller (eq. `example_u`)
//! as one ODE, integrated by an adaptive 8th-order Dormand–Prince method. The monolithic
//! reference ([`crate::monolithic`]) runs it cycle after cycle; the safeguard's envelope
//! ([`crate::safeguard::envelope`]) predicts one cycle with it, its extremes and its cost
//! ([`cycle_extremes`]).

use fmu_plant::physics::{Params, State};
use nalgebra::Matrix3;
use ode_solvers::{Dop853, OutputType, System, Vector5};

use crate::cost::{Cost, CostKind};
use crate::gains::{lyapunov_p, Gains};
use crate::law::{tracking_error, Measurement, NominalModel, Quotients};
use crate::reference::{Curve, RefPoint, Reference};
pub use crate::refusal::Extremes;

pub(crate) struct ContinuousLoop<'a> {
    pub plant: &'a Params,
    pub model: &'a NominalModel,
    pub reference: &'a Reference,
    pub gains: Gains,
    pub p: Matrix3<f64>,
    pub cost: Cost,
    /// `reference` and `model`'s quotients, divided out once ([`Reference::curve`],
    /// [`NominalModel::quotients`]): the right-hand side is evaluated 16 times per step, and
    /// with the reference and the acceleration evaluated once per evaluation a predicted cycle
    /// took 212–216 µs instead of 246–292 µs (`tests/prediction_cost.rs`; docs/design.md,
    /// "What the safeguard costs").
    curve: Curve,
    quotients: Quotients,
}

/// The state of the ODE: x, v, i, the integral cost so far and the time τ since the cycle
/// start. τ is a state (τ' = 1) so that the system is autonomous: ode_solvers 0.6's DOP853 has
/// the wrong node c12 = 0 (instead of 1; srenevey/ode-solvers PR #42), which evaluates stage 12
/// at the step start and makes the method first order in an explicit time argument. Every
/// explicit RK method integrates τ' = 1 exactly, so the stages see τ at their correct nodes.
pub(crate) type Y = Vector5<f64>;

impl<'a> ContinuousLoop<'a> {
    pub fn new(
        plant: &'a Params,
        model: &'a NominalModel,
        reference: &'a Reference,
        gains: Gains,
        p: Matrix3<f64>,
        cost: Cost,
    ) -> Self {
        ContinuousLoop {
            plant,
            model,
            reference,
            gains,
            p,
            cost,
            curve: reference.curve(),
            quotients: model.quotients(),
        }
    }

    pub fn measurement(&self, y: &Y) -> Measurement {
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

    pub fn voltage(&self, t: f64, m: &Measurement) -> f64 {
        self.law(m, &self.curve.at(t))
    }

    /// u of eq. `example_u` at the measurement `m` and the reference point `r` (NaN where the
    /// law is not defined).
    fn law(&self, m: &Measurement, r: &RefPoint) -> f64 {
        self.model
            .control_with(&self.quotients, m, r, &self.gains, &self.p)
            .unwrap_or(f64::NAN)
    }
}

impl System<f64, Y> for ContinuousLoop<'_> {
    fn system(&self, _t: f64, y: &Y, dy: &mut Y) {
        // The cycle is [0, tf]: the integrated τ may end a few ulp past tf, where the reference
        // is held (zero jerk) instead of the polynomial's end value.
        let t = y[4].min(self.reference.cycle_time);
        let m = self.measurement(y);
        let r = self.curve.at(t);
        let u = self.law(&m, &r);
        // The plant's derivatives (`Params::derivatives`) with the acceleration of `m`.
        let s = m.state();
        let di = self.plant.current_rate(&s, u);
        let z = tracking_error(&m, &r);
        *dy = Y::new(m.v, m.acc, di, self.cost.rate(&z, u), 1.0);
    }
}

/// The envelope's predictions: the solver's largest step [s] (its dense output samples every
/// millisecond): ten times the reference's, so that a predicted cycle costs about a tenth.
const ENVELOPE_MAX_STEP: f64 = 1e-2;

/// No cost: the weights 0 (a prediction that needs only the extremes).
pub const NO_COST: Cost = Cost {
    kind: CostKind::Terminal,
    weights: [0.0; 3],
    control_weight: 0.0,
    scale: 1.0,
};

/// One cycle of the continuous loop with `gains` on the plant `plant` from `start`, sampled
/// every millisecond (dense output): the smallest gap and the largest current, and the
/// cycle's `cost` Q (eq. `cost_function_example` at the cycle's end, or eq. `cost_function2`
/// integrated with the loop). `Err` if the loop leaves the model's domain on the way (the gap
/// closes, the law fails).
pub fn cycle_extremes(
    plant: &Params,
    start: &State,
    model: &NominalModel,
    reference: &Reference,
    gains: &Gains,
    cost: &Cost,
    rtol: f64,
) -> Result<(Extremes, f64), String> {
    let p = lyapunov_p(gains).ok_or("no Lyapunov matrix for the gains")?;
    let sys = ContinuousLoop::new(plant, model, reference, *gains, p, *cost);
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
    let last = solver
        .y_out()
        .last()
        .ok_or("the predicted cycle has no output")?;
    let q = match cost.kind {
        CostKind::Terminal => {
            let sys = ContinuousLoop::new(plant, model, reference, *gains, p, *cost);
            cost.quadratic(&tracking_error(&sys.measurement(last), &reference.at(tf)))
        }
        CostKind::Integral => last[3],
    };
    if !q.is_finite() {
        return Err("the predicted cycle's cost is not finite".into());
    }
    Ok((ex, q))
}
