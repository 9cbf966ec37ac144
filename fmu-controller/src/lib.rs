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
pub mod held;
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
    Capabilities, DefaultExperiment, EventLog, InputPolynomial, Model, ModelInfo, Num, StepError,
    Values,
};
use serde::{Deserialize, Serialize};

use cost::CostKind;
use held::{Coupling, Held};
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
    /// What the master does with u: the `coupling` parameter until the automatic mode has
    /// decided (at the first doStep).
    coupling: Coupling,
    /// The held-input law's memory (couplings 2 and 3).
    held: Held,
    /// (u̇, ü) output at initialization: the automatic mode's hypothesis of a master that
    /// forwards them.
    init_du: [f64; 2],
    /// The last step's length [s] (None before the first doStep).
    h_last: Option<f64>,
    /// (u̇, ü) recomputed for inputs set after the last step (a get after a set).
    after_set_du: Option<[f64; 2]>,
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

    /// The held-input law with the gains in force.
    fn held_law<R>(&self, f: impl FnOnce(&held::Law) -> R) -> R {
        let l = &self.learner;
        let p = l.p();
        f(&held::Law {
            model: &l.settings.model,
            reference: &l.settings.reference,
            gains: l.gains(),
            p: &p,
        })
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
        values.set_r(vr::GAINS_FRACTION, l.fraction());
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

    /// The cycle that cost `q` ended at the step ending at `t_end`: the learner chooses the
    /// next cycle's gains (or the external ones are applied).
    fn end_cycle(
        &mut self,
        values: &Values,
        cycle: i32,
        q: f64,
        t_end: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let l = &mut self.learner;
        let outcome = l
            .finish_cycle(t_end, q, Some(h))
            .map_err(|e| StepError::Discard(format!("cycle {cycle}: {e}")))?;
        if log.events_enabled() {
            log.event(&format!(
                "cycle {} -> {cycle} at t = {} s: Q = {q}; candidate gains {:?}; applied {:?}{}",
                self.last_cycle,
                Num(t_end),
                outcome.candidate,
                outcome.applied,
                outcome
                    .refused
                    .map(|w| format!(" (candidate refused: {w})"))
                    .unwrap_or_default()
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
        Ok(())
    }

    /// The integral cost after a step (trapezoid) and its integrand now, with the check that
    /// the step leaves every number of the state finite (a huge h or input can overflow the
    /// integral or the reference time). Only the integral cost keeps them (0 otherwise).
    fn next_integral(
        &self,
        new_cycle: bool,
        rate: f64,
        tau: f64,
        h: f64,
        t_end: f64,
    ) -> Result<(f64, f64), StepError> {
        if self.learner.settings.cost.kind != CostKind::Integral {
            return if tau.is_finite() {
                Ok((0.0, 0.0))
            } else {
                Err(StepError::Discard(format!(
                    "a step of h = {} s to t = {} s overflows the reference time",
                    Num(h),
                    Num(t_end)
                )))
            };
        }
        let integral = if new_cycle {
            0.0
        } else {
            self.integral + 0.5 * (self.rate_last + rate) * h
        };
        if !(integral.is_finite() && rate.is_finite() && tau.is_finite()) {
            return Err(StepError::Discard(format!(
                "a step of h = {} s to t = {} s overflows the cost integral or the reference time ({}, {})",
                Num(h),
                Num(t_end),
                Num(integral),
                Num(tau)
            )));
        }
        Ok((integral, rate))
    }

    /// The first step tells the sampled-data limit; the gains applied at initialization that
    /// fail it stay for the first cycle, with a message.
    fn observe_step(&mut self, h: f64, log: &dyn EventLog) {
        let l = &mut self.learner;
        if let Err(why) = l.observe_step(h) {
            if log.events_enabled() {
                log.event(&format!(
                    "the gains applied at initialization {:?} fail the safeguard's sampled-data limit at h = {} s: {why}; they stay for the first cycle",
                    l.gains(),
                    Num(h)
                ));
            }
        }
    }

    /// One step ending at `t_end` with the output derivatives forwarded (coupling 1, see
    /// `Model::do_step`): end the cycle if `new_cycle`, then the voltage, the cost integrand and
    /// the output derivatives at `t_end`.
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
            let cost = &self.learner.settings.cost;
            let q = match cost.kind {
                CostKind::Terminal => cost.quadratic(&z_last),
                CostKind::Integral => self.integral,
            };
            self.end_cycle(values, cycle, q, t_end, h, log)?;
        }
        let tau = if new_cycle { 0.0 } else { self.tau + h };
        let (u, r, z) = self
            .evaluate(&y, tau)
            .map_err(|e| StepError::Discard(format!("control law at t = {} s: {e}", Num(t_end))))?;
        let rate = self.learner.settings.cost.rate(&z, u);
        let du = self
            .output_derivatives(&y, tau, u, Some(h), new_cycle)
            .map_err(|e| {
                StepError::Discard(format!(
                    "derivatives of u at t = {} s along the nominal closed loop: {e}",
                    Num(t_end)
                ))
            })?;
        if !du.iter().all(|d| d.is_finite()) {
            return Err(StepError::Discard(format!(
                "output derivatives of u {du:?} at t = {} s",
                Num(t_end)
            )));
        }
        let (integral, rate) = self.next_integral(new_cycle, rate, tau, h, t_end)?;
        self.commit(h, log, integral, rate, tau, u, du, z);
        Ok(r)
    }

    /// The end of a successful step: nothing can fail from here on.
    #[allow(clippy::too_many_arguments)]
    fn commit(
        &mut self,
        h: f64,
        log: &dyn EventLog,
        integral: f64,
        rate: f64,
        tau: f64,
        u: f64,
        du: [f64; 2],
        z: nalgebra::Vector3<f64>,
    ) {
        self.observe_step(h, log);
        self.integral = integral;
        self.rate_last = rate;
        self.tau = tau;
        self.u = u;
        self.du = du;
        self.z_last = z.into();
    }

    /// One step with u held by the master (couplings 2 and 3, see [`held`]): at a new cycle,
    /// the finished cycle's cost from its error predicted at t_f and the first held value of
    /// the new cycle planned from the reset state; otherwise the value held over the next step.
    fn advance_held(
        &mut self,
        values: &Values,
        cycle: i32,
        new_cycle: bool,
        t_end: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<RefPoint, StepError> {
        let mut y = measurement(values);
        let coupling = self.coupling;
        let mut held = self.held.clone();
        if self.h_last.is_none() && coupling == Coupling::Jacobi && held::no_inputs(&y) {
            log.warning(&format!(
                "the inputs of the first doStep are all 0: the master passed no values before the first step (fmpy's \
                 simulate_ssp does this); taken as the inputs at initialization {:?}, with u = 0 V held by the plant \
                 over the first step",
                held.reset_state()
            ));
            y = *held.reset_state();
            held.first_step_held(0.0);
        }
        let held_error = |e: held::HeldError| {
            StepError::Discard(format!(
                "held voltage for the step after t = {} s ({}): {e}",
                Num(t_end),
                coupling.name()
            ))
        };
        let (c, now, tau) = if new_cycle {
            let z_end = self.held_law(|law| held.cycle_end(law, coupling, &y, h));
            let cost = &self.learner.settings.cost;
            let q = match cost.kind {
                CostKind::Terminal => cost.quadratic(&z_end),
                CostKind::Integral => {
                    self.integral + 0.5 * (self.rate_last + cost.rate(&z_end, held.u_run)) * h
                }
            };
            self.end_cycle(values, cycle, q, t_end, h, log)?;
            let c = self
                .held_law(|law| held.plan_cycle_start(law, coupling, &y, h))
                .map_err(held_error)?;
            (c, *held.reset_state(), 0.0)
        } else {
            let (c, now) = self
                .held_law(|law| held.step(law, coupling, &y, h))
                .map_err(held_error)?;
            (c, now, held.tau)
        };
        let r = self.learner.settings.reference.at(tau);
        let z = law::tracking_error(&now, &r);
        let rate = self.learner.settings.cost.rate(&z, c);
        if !c.is_finite() {
            return Err(held_error(held::HeldError::Law(LawError::NotFinite {
                u: c,
            })));
        }
        let (integral, rate) = self.next_integral(new_cycle, rate, tau, h, t_end)?;
        self.held = held;
        // A held value has no derivatives.
        self.commit(h, log, integral, rate, tau, c, [0.0; 2], z);
        Ok(r)
    }

    /// What the first doStep's inputs show of the master (see [`held::decide`]).
    fn observed_coupling(&self, values: &Values, h: f64) -> Option<Coupling> {
        held::decide(
            &self.learner.settings.model,
            self.held.reset_state(),
            self.held.u_run,
            self.init_du,
            &measurement(values),
            h,
        )
    }

    /// A coupling set explicitly, checked at the first doStep against what the inputs show: a
    /// mismatch is warned about (docs/design.md measures what it does), the run goes on.
    fn check_coupling(&self, values: &Values, h: f64, log: &dyn EventLog) {
        match self.observed_coupling(values, h) {
            Some(seen) if seen != self.coupling => log.warning(&format!(
                "coupling = {} ({}), but the first doStep's inputs show {} (coupling = {}): the loop \
                 will be inaccurate or diverge; set coupling to {} or 4 (automatic)",
                self.coupling.code(),
                self.coupling.name(),
                seen.name(),
                seen.code(),
                seen.code()
            )),
            _ => {}
        }
    }

    /// The automatic coupling, decided at the first doStep (see [`held::decide`]).
    fn decide_coupling(&mut self, values: &Values, h: f64, log: &dyn EventLog) {
        let decided = self.observed_coupling(values, h);
        self.coupling = decided.unwrap_or(Coupling::Derivatives);
        if log.events_enabled() {
            log.event(&match decided {
                Some(c) => format!("coupling 4 (automatic): the first doStep's inputs show {}", c.name()),
                None => format!(
                    "coupling 4 (automatic): the first doStep's inputs do not tell the master's timing; \
                     taken as {} (set coupling to 2 or 3 if the master holds u)",
                    Coupling::Derivatives.name()
                ),
            });
        }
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
        let held = Held::new(&measurement(values), 0.0, &settings.model);
        let coupling = settings.coupling;
        Controller {
            learner: Learner::new(settings, 0.0).expect("the start values are valid settings"),
            last_cycle: values.i(vr::CYCLE),
            tau: 0.0,
            z_last: [0.0; 3],
            integral: 0.0,
            rate_last: 0.0,
            u: 0.0,
            du: [0.0; 2],
            coupling,
            held,
            init_du: [0.0; 2],
            h_last: None,
            after_set_du: None,
        }
    }

    fn initialize(&mut self, values: &mut Values, start_time: f64) -> Result<(), String> {
        let parameters = Parameters::from_values(values);
        let settings = Settings::from_parameters(&parameters, values).map_err(|e| e.to_string())?;
        let mut learner = Learner::new(settings, start_time)?;
        // The plant resets to the state it starts in: the inputs now.
        learner.set_reset(values.r(vr::X), values.r(vr::V));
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
        // Only the integral cost keeps its integrand (see `next_integral`).
        self.rate_last = match self.learner.settings.cost.kind {
            CostKind::Integral => {
                let rate = self.learner.settings.cost.rate(&z, u);
                if !rate.is_finite() {
                    return Err(format!(
                        "the integral cost's integrand at the initial inputs {y:?} is {rate}"
                    ));
                }
                rate
            }
            CostKind::Terminal => 0.0,
        };
        self.du = self
            .output_derivatives(&y, 0.0, u, None, false)
            .map_err(|e| e.to_string())?;
        // The first step's value is the law at the initial inputs in every coupling: the step
        // is not known before the first doStep (docs/design.md, "Masters that hold the
        // voltage"); the held law starts from these inputs as the plant's reset state.
        self.coupling = self.learner.settings.coupling;
        self.held = Held::new(&y, u, &self.learner.settings.model);
        self.init_du = self.du;
        self.h_last = None;
        self.after_set_du = None;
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
        let deciding = self.coupling == Coupling::Auto;
        // A cycle end changes the learner, the automatic mode its coupling: keep a copy (plain
        // data, once a cycle) to undo it if the step fails. Any other step computes everything
        // before it changes anything.
        let backup = (new_cycle || deciding).then(|| self.clone());
        if deciding {
            self.decide_coupling(values, h, log);
        } else if self.h_last.is_none() {
            self.check_coupling(values, h, log);
        }
        let result = match self.coupling {
            Coupling::Derivatives => self.advance(values, cycle, new_cycle, t + h, h, log),
            _ => self.advance_held(values, cycle, new_cycle, t + h, h, log),
        };
        match result {
            Ok(r) => {
                self.h_last = Some(h);
                self.after_set_du = None;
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
            (vr::U, 1 | 2) => Ok(self.after_set_du.unwrap_or(self.du)[order as usize - 1]),
            _ => Err(format!(
                "only the derivatives of u are provided, not of value reference {vr}"
            )),
        }
    }

    /// A restored state (after initialization): its settings are its parameter values, its
    /// learner consistent with them (see [`learner::Learner::check_restored`]), its own numbers
    /// finite and in range, and its outputs what it computes.
    fn check_restored(&self, values: &Values, initialized: bool) -> Result<Values, String> {
        let mut derived = values.clone();
        if !initialized {
            return Ok(derived);
        }
        let settings = Settings::from_values(values).map_err(|e| e.to_string())?;
        if settings != self.learner.settings {
            return Err(format!(
                "the controller's settings are not its parameter values: {}",
                settings::first_difference(&self.learner.settings, &settings)
            ));
        }
        self.learner.check_restored()?;
        let finite = |name: &str, xs: &[f64]| {
            if xs.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(format!("{name} = {xs:?} is not finite"))
            }
        };
        finite("u", &[self.u, self.integral, self.rate_last])?;
        finite("du", &self.du)?;
        finite("init_du", &self.init_du)?;
        finite("z", &self.z_last)?;
        if let Some(d) = &self.after_set_du {
            finite("after_set_du", d)?;
        }
        // Past t_f the reference holds: a master that raises no cycle event runs on there.
        if !(self.tau >= 0.0 && self.tau.is_finite()) {
            return Err(format!("reference time tau = {} s", Num(self.tau)));
        }
        if self.h_last.is_some_and(|h| !(h > 0.0 && h.is_finite())) {
            return Err(format!("last step {:?}", self.h_last));
        }
        let configured = settings.coupling;
        let decided_ok = self.coupling == configured
            || (configured == Coupling::Auto
                && self.h_last.is_some()
                && self.coupling != Coupling::Auto);
        if !decided_ok {
            return Err(format!(
                "coupling {:?} with the parameter coupling = {}",
                self.coupling,
                configured.code()
            ));
        }
        self.held.check_restored()?;
        let r = settings.reference.at(self.tau);
        self.write_outputs(&mut derived, &r);
        Ok(derived)
    }

    /// A get after a set at a communication point: z from the inputs as set; with coupling 1
    /// also u and its derivatives from the law at them (with the gains in force and the
    /// reference time of the communication point; a new cycle input is taken into account at
    /// the next doStep). In the held and the automatic couplings u stays the value output at
    /// the last doStep (or at initialization): it is what the master holds over the coming
    /// step. Nothing the next doStep computes changes.
    fn outputs_after_set(&mut self, values: &mut Values) -> Result<(), String> {
        let y = measurement(values);
        let tau = self.tau;
        let r = self.learner.settings.reference.at(tau);
        let z = law::tracking_error(&y, &r);
        if self.coupling == Coupling::Derivatives {
            let (u, _, _) = self
                .evaluate(&y, tau)
                .map_err(|e| format!("the control law at the inputs as set {y:?}: {e}"))?;
            let du = self
                .output_derivatives(&y, tau, u, self.h_last, false)
                .map_err(|e| format!("the derivatives of u at the inputs as set: {e}"))?;
            values.set_r(vr::U, u);
            self.after_set_du = Some(du);
        }
        for (vr, z) in [(vr::Z1, z[0]), (vr::Z2, z[1]), (vr::Z3, z[2])] {
            values.set_r(vr, z);
        }
        Ok(())
    }
}
