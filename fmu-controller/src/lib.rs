//! The learning controller FMU (`mes_controller`): the robust input-output linearizing
//! controller of Theorem 1 (eq. `example_u`) whose gains are auto-tuned once per cycle by
//! multi-parametric extremum seeking (Theorem 2, eqs. `partial_para_estimat`, `gains_update`)
//! or by the learners 2 and 3.
//!
//! The control laws are plain Rust modules (no FMI); the FMU is its variable table
//! ([`variables`]), the settings decoded from it ([`settings`]), its documentation
//! ([`documentation`]) and the glue below: what one communication step does.

pub mod coords;
pub mod cost;
pub mod cycle_es;
pub mod documentation;
pub mod gains;
pub mod law;
pub mod learner;
pub mod mes;
pub mod monolithic;
pub mod prediction;
pub mod reference;
pub mod settings;
pub mod variables;
pub mod window_ls;

use fmi2_slave::{
    Capabilities, DefaultExperiment, EventLog, InputPolynomial, Model, ModelInfo, StepError, Values,
};
use serde::{Deserialize, Serialize};

use cost::CostKind;
use law::{LawError, Measurement};
use learner::Learner;
use prediction::{ClosedLoop, Extrapolation};
use reference::RefPoint;
pub use settings::Settings;
pub use variables::{vr, Parameters, VARIABLES};

/// The settings of a run from the controller's parameter values (see [`Settings`]).
pub fn settings_from(values: &Values) -> Result<Settings, String> {
    Settings::from_values(values).map_err(|e| e.to_string())
}

/// Horizon [s] of the prediction that gives the Taylor derivatives of u at initialization.
const TAYLOR_HORIZON: f64 = 1e-6;

/// The controller as the FMI layer sees it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Controller {
    /// The learner with the settings it runs with (from the start values until
    /// initialization).
    learner: Learner,
    last_cycle: i32,
    /// Time since the running cycle's reference started, accumulated step by step [s], so
    /// that every cycle sees the same reference times (no rounding of t − t_cycle_start).
    tau: f64,
    /// Tracking error at the last communication point.
    z_last: [f64; 3],
    /// ∫ of the integral cost's integrand over the running cycle so far, and its last sample.
    integral: f64,
    rate_last: f64,
    u: f64,
    /// (u̇, ü) at the last communication point.
    du: [f64; 2],
}

fn measurement(values: &Values) -> Measurement {
    Measurement {
        x: values.r(vr::X),
        v: values.r(vr::V),
        acc: values.r(vr::ACC),
        i: values.r(vr::I),
    }
}

impl Controller {
    /// Voltage, tracking error and reference for inputs `y` at reference time `tau`.
    fn evaluate(
        &self,
        y: &Measurement,
        tau: f64,
    ) -> Result<(f64, RefPoint, nalgebra::Vector3<f64>), LawError> {
        let l = &self.learner;
        let r = l.settings.reference.at(tau);
        let u = l.settings.model.control(y, &r, l.gains(), &l.p())?;
        Ok((u, r, law::tracking_error(y, &r)))
    }

    fn write_outputs(&self, values: &mut Values, r: &RefPoint) {
        let l = &self.learner;
        let g = l.gains();
        let c = l.candidate();
        let centre = l.centre();
        for (vr, x) in [
            (vr::K1_CENTRE, centre.k1),
            (vr::K2_CENTRE, centre.k2),
            (vr::K3_CENTRE, centre.k3),
            (vr::K_CENTRE, centre.k),
            (vr::U, self.u),
            (vr::K1, g.k1),
            (vr::K2, g.k2),
            (vr::K3, g.k3),
            (vr::K, g.k),
            (vr::Q, l.q_last().unwrap_or(0.0)),
            (vr::Z1, self.z_last[0]),
            (vr::Z2, self.z_last[1]),
            (vr::Z3, self.z_last[2]),
            (vr::X_REF, r.x),
            (vr::V_REF, r.v),
            (vr::A_REF, r.a),
            (vr::Q_FIRST, l.q_first().unwrap_or(0.0)),
            (vr::K1_CANDIDATE, c.k1),
            (vr::K2_CANDIDATE, c.k2),
            (vr::K3_CANDIDATE, c.k3),
            (vr::K_CANDIDATE, c.k),
        ] {
            values.set_r(vr, x);
        }
        values.set_i(vr::ITERATION, l.iterations() as i32);
        values.set_i(vr::REJECTIONS, l.rejections() as i32);
        values.set_i(vr::AMPLITUDE_LEVEL, l.schedule_level() as i32);
        values.set_b(vr::GAINS_REJECTED, l.rejected());
        values.set_b(vr::GAINS_ADMISSIBLE, g.is_admissible());
    }

    /// (u̇, ü) for the coming step of length h (None: at initialization, h is not known yet).
    fn output_derivatives(
        &self,
        y: &Measurement,
        tau: f64,
        u: f64,
        h: Option<f64>,
        new_cycle: bool,
    ) -> Result<[f64; 2], LawError> {
        let l = &self.learner;
        let p = l.p();
        let law = ClosedLoop {
            model: &l.settings.model,
            reference: &l.settings.reference,
            gains: l.gains(),
            p: &p,
        };
        match (l.settings.extrapolation, h) {
            // If the prediction leaves the model's domain (e.g. closes the gap within the step),
            // fall back to the tangent rather than end the run.
            (Extrapolation::Predictive, Some(h)) => law
                .quadratic(tau, y, u, h)
                .or_else(|_| Ok([law.tangent(tau, y, u)?, 0.0])),
            // At initialization the master's step is not known yet: the quadratic over a short
            // horizon is the Taylor polynomial (u̇, ü) along the nominal closed loop.
            (Extrapolation::Predictive, None) => law.quadratic(tau, y, u, TAYLOR_HORIZON),
            (Extrapolation::BackwardDifference, Some(h)) if !new_cycle => {
                Ok([(u - self.u) / h, 0.0])
            }
            _ => Ok([law.tangent(tau, y, u)?, 0.0]),
        }
    }

    /// One step ending at `t_end` (see `Model::do_step`): end the cycle if `new_cycle`, then
    /// the voltage, the cost integrand and the output derivatives at `t_end`.
    fn advance(
        &mut self,
        values: &Values,
        cycle: i32,
        new_cycle: bool,
        t_end: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<RefPoint, StepError> {
        let y = measurement(values);
        if new_cycle {
            // The cycle ended at the last communication point before the reset.
            let z_last = self.z_last.into();
            let integral = self.integral;
            let l = &mut self.learner;
            let q = match l.settings.cost.kind {
                CostKind::Terminal => l.settings.cost.quadratic(&z_last),
                CostKind::Integral => integral,
            };
            let outcome = l
                .finish_cycle(t_end, q, Some(h))
                .map_err(|e| StepError::Discard(format!("cycle {cycle}: {e}")))?;
            if log.events_enabled() {
                log.event(&format!(
                    "cycle {} -> {cycle} at t = {t_end}: Q = {q}; candidate gains {:?}; applied {:?}{}",
                    self.last_cycle,
                    outcome.candidate,
                    outcome.applied,
                    outcome.refused.map(|w| format!(" (candidate refused: {w})")).unwrap_or_default()
                ));
            }
            if l.is_external() {
                let gains = settings::external_gains(&Parameters::from_values(values));
                if let Err(why) = l.apply_external(gains) {
                    if log.events_enabled() {
                        log.event(&format!("cycle {cycle}: external gains refused: {why}"));
                    }
                }
            }
            self.last_cycle = cycle;
        }
        let tau = if new_cycle { 0.0 } else { self.tau + h };
        let (u, r, z) = self
            .evaluate(&y, tau)
            .map_err(|e| StepError::Discard(format!("control law at t = {t_end}: {e}")))?;
        let rate = self.learner.settings.cost.rate(&z, u);
        let du = self
            .output_derivatives(&y, tau, u, Some(h), new_cycle)
            .map_err(|e| {
                StepError::Discard(format!(
                    "derivatives of u at t = {t_end} along the nominal closed loop: {e}"
                ))
            })?;
        if !du.iter().all(|d| d.is_finite()) {
            return Err(StepError::Discard(format!(
                "output derivatives of u {du:?} at t = {t_end}"
            )));
        }
        // Nothing can fail from here on.
        let l = &mut self.learner;
        if let Err(why) = l.observe_step(h) {
            if log.events_enabled() {
                log.event(&format!(
                    "the gains applied at initialization {:?} fail the safeguard's sampled-data limit at h = {h}: {why}; they stay for the first cycle",
                    l.gains()
                ));
            }
        }
        self.integral = if new_cycle {
            0.0
        } else {
            self.integral + 0.5 * (self.rate_last + rate) * h
        };
        self.rate_last = rate;
        self.tau = tau;
        self.u = u;
        self.du = du;
        self.z_last = z.into();
        Ok(r)
    }
}

impl Model for Controller {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "mes_controller",
        model_name: "mes_controller",
        description: "Robust input-output linearizing controller of the electromagnetic actuator with gains auto-tuned \
                      cycle after cycle by multi-parametric extremum seeking (Benosman, CDC 2015)",
        author: "MES auto-tuning project",
        version: env!("CARGO_PKG_VERSION"),
        variables: VARIABLES,
        capabilities: Capabilities { can_interpolate_inputs: false, max_output_derivative_order: 2 },
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, tolerance: 1e-10, step_size: 1e-5 },
        extra_log_categories: &[],
        documentation_html: documentation::DOCUMENTATION,
    };

    fn new(values: &Values) -> Self {
        // The start values are valid settings (a test says so); initialization replaces them
        // with the master's.
        let settings = Settings::from_values(values).expect("the start values are valid settings");
        Controller {
            learner: Learner::new(settings, 0.0).expect("the start values are valid settings"),
            last_cycle: values.i(vr::CYCLE),
            tau: 0.0,
            z_last: [0.0; 3],
            integral: 0.0,
            rate_last: 0.0,
            u: 0.0,
            du: [0.0; 2],
        }
    }

    fn initialize(&mut self, values: &mut Values, start_time: f64) -> Result<(), String> {
        let parameters = Parameters::from_values(values);
        let settings = Settings::from_parameters(&parameters, values).map_err(|e| e.to_string())?;
        let mut learner = Learner::new(settings, start_time)?;
        if learner.is_external() {
            // A refusal keeps the nominal gains and is reported in the outputs.
            let _ = learner.apply_external(settings::external_gains(&parameters));
        }
        self.learner = learner;
        self.last_cycle = values.i(vr::CYCLE);
        self.tau = 0.0;
        self.integral = 0.0;
        let y = measurement(values);
        let (u, r, z) = self
            .evaluate(&y, 0.0)
            .map_err(|e| format!("at the initial inputs {y:?}: {e}"))?;
        self.u = u;
        self.z_last = z.into();
        self.rate_last = self.learner.settings.cost.rate(&z, u);
        self.du = self
            .output_derivatives(&y, 0.0, u, None, false)
            .map_err(|e| e.to_string())?;
        self.write_outputs(values, &r);
        Ok(())
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        _inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let cycle = values.i(vr::CYCLE);
        let new_cycle = cycle != self.last_cycle;
        // A cycle end changes the learner: keep a copy (plain data, once a cycle) to undo it if
        // the step fails. Any other step computes everything before it changes anything.
        let backup = new_cycle.then(|| self.clone());
        match self.advance(values, cycle, new_cycle, t + h, h, log) {
            Ok(r) => {
                self.write_outputs(values, &r);
                Ok(())
            }
            Err(e) => {
                if let Some(b) = backup {
                    *self = b;
                }
                Err(e)
            }
        }
    }

    fn output_derivative(
        &self,
        _values: &Values,
        vr: fmi2_slave::Vr,
        order: u32,
    ) -> Result<f64, String> {
        match (vr, order) {
            (vr::U, 1 | 2) => Ok(self.du[order as usize - 1]),
            _ => Err(format!(
                "only the derivatives of u are provided, not of value reference {vr}"
            )),
        }
    }
}
