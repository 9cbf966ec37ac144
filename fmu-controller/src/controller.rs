//! The controller FMU (`mes_controller`) as the FMI layer sees it: initialization, what one
//! communication step does, the output derivatives, and the checks of a restored state. The
//! laws it runs are the plain modules of this crate; this is only the glue.

use fmi2_slave::{
    Clock, EventInfo, EventLog, InputPolynomial, Model, ModelInfo, Num, StepError, Values, Vr,
};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::closed_loop::Extrapolation;
use crate::cost::CostKind;
use crate::coupling::Coupling;
use crate::documentation;
use crate::held::Held;
use crate::law::{self, CycleLaw, LawError, Measurement};
use crate::learner::Learner;
use crate::outputs;
use crate::reference::RefPoint;
use crate::settings::{self, Settings};
use crate::variables::{vr, Parameters, VARIABLES};

/// Horizon [s] of the prediction that gives the Taylor derivatives of u at initialization.
const TAYLOR_HORIZON: f64 = 1e-6;

/// The value reference of the input clock `cycle_reset` (FMI 3.0 only): after the variables.
pub const CYCLE_RESET: Vr = VARIABLES.len() as Vr;

/// The controller's clocks (FMI 3.0 only; FMI 2.0 has the Int32 input `cycle` alone).
const CLOCKS: &[Clock] = &[Clock::input_triggered(
    CYCLE_RESET,
    "cycle_reset",
    "FMI 3.0: activated by the importer in Event Mode at the end of the step that ends the running cycle \
     (t_f = cycle_time after its start), it ends the cycle there as a new 'cycle' input does in that step: the \
     cycle's cost, the learner's update, the safeguard's verdict, the next gains, the reference and the cost \
     restarted, from the inputs as set in the Event Mode (the clock path of the cycle end; the Int32 input \
     'cycle' is the other, for importers without clocks: use one of the two)",
)];

/// The controller before a step that reached the running cycle's end with no new `cycle`
/// input, and that step's (t, h): the FMI 3.0 clock `cycle_reset` at the step's end ends the
/// cycle by doing that step again from here as a step that sees a new `cycle` does
/// ([`Controller::clock_event`]), so that both paths end a cycle with the same code and the
/// same numbers.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BoundaryStart {
    pub(crate) before: Controller,
    pub(crate) t: f64,
    pub(crate) h: f64,
}

/// The controller as the FMI layer sees it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Controller {
    /// What the controller runs with (from the start values until initialization).
    pub(crate) settings: Settings,
    /// The cycle-to-cycle learning and the gains in force.
    pub(crate) learner: Learner,
    pub(crate) last_cycle: i32,
    /// Time since the running cycle's reference started, accumulated step by step [s], so
    /// that every cycle sees the same reference times (no rounding of t − t_cycle_start).
    pub(crate) tau: f64,
    /// Tracking error at the last communication point.
    pub(crate) z_last: [f64; 3],
    /// ∫ of the integral cost's integrand over the running cycle so far, and its last sample.
    pub(crate) integral: f64,
    pub(crate) rate_last: f64,
    pub(crate) u: f64,
    /// (u̇, ü) at the last communication point.
    pub(crate) du: [f64; 2],
    /// What the master does with u: the `coupling` parameter until the automatic mode has
    /// decided (at the first doStep).
    pub(crate) coupling: Coupling,
    /// The held-input law's memory (couplings 2 and 3).
    pub(crate) held: Held,
    /// (u̇, ü) output at initialization: the automatic mode's hypothesis of a master that
    /// forwards them.
    pub(crate) init_du: [f64; 2],
    /// The last step's length [s] (None before the first doStep).
    pub(crate) h_last: Option<f64>,
    /// (u̇, ü) recomputed for inputs set after the last step (a get after a set).
    pub(crate) after_set_du: Option<[f64; 2]>,
    /// What u, z and (u̇, ü) were computed from at initialization or the last step: the inputs,
    /// u before that step and whether it started a cycle, so that a restored state's derived
    /// values are checked against their recomputation ([`Controller::check_derived`]).
    pub(crate) y_last: Measurement,
    pub(crate) u_before: f64,
    pub(crate) new_cycle_last: bool,
    /// The reference ended with no change of `cycle` (said once per instance).
    pub(crate) missed_cycle_end: bool,
    /// A held coupling whose order (Jacobi or plant first) the inputs have not yet confirmed:
    /// every doStep of the first cycle tests the transition between consecutive inputs
    /// ([`coupling::transition`]); the automatic mode switches to what it shows, a coupling set
    /// explicitly is warned about.
    pub(crate) order_open: bool,
    /// The time the running cycle started at (initialization or the step that reset) [s].
    pub(crate) cycle_started_at: f64,
    /// Said once per instance: a cycle input that changed off the reference's end, and a loop
    /// that is diverging.
    pub(crate) off_boundary_warned: bool,
    pub(crate) diverging_warned: bool,
    /// Instantiated as fmi2ModelExchange and past its first event: the cycle runs on the
    /// importer's time and the continuous state `integral` ([`crate::model_exchange`]).
    pub(crate) model_exchange: bool,
    /// Model Exchange: the inputs at the last fmi2EnterEventMode (before the event iteration
    /// passes the plant's reset on), from which a cycle ending at that event takes its terminal
    /// cost.
    pub(crate) me_event_inputs: Option<Measurement>,
    /// Co-Simulation, after a step that reached the running cycle's end with no new `cycle`:
    /// the controller before it, for the clock `cycle_reset` (None after every other step; not
    /// serialized when None, so the FMI 2.0 FMU states are as before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) boundary_start: Option<Box<BoundaryStart>>,
}

pub(crate) fn measurement(values: &Values) -> Measurement {
    Measurement {
        x: values.r(vr::X),
        v: values.r(vr::V),
        acc: values.r(vr::ACC),
        i: values.r(vr::I),
    }
}

/// What the end of a successful step stores.
struct Commit {
    h: f64,
    /// The inputs the step's values were computed from, and whether it started a cycle.
    y: Measurement,
    new_cycle: bool,
    integral: f64,
    rate: f64,
    tau: f64,
    u: f64,
    du: [f64; 2],
    z: Vector3<f64>,
}

impl Controller {
    /// The law with the gains in force.
    pub(crate) fn with_law<R>(&self, f: impl FnOnce(&CycleLaw) -> R) -> R {
        let s = &self.settings;
        let p = self.learner.p();
        f(&CycleLaw {
            model: &s.model,
            reference: &s.reference,
            gains: self.learner.gains(),
            p: &p,
        })
    }

    fn write_outputs(&self, values: &mut Values, r: &RefPoint) {
        outputs::write(values, &self.learner, self.u, &self.z_last, r);
        values.set_r(vr::COST_INTEGRAL, self.integral);
        values.set_r(vr::DER_COST_INTEGRAL, self.rate_last);
    }

    /// (u̇, ü) for the coming step of length h (None: at initialization, h is not known yet).
    pub(crate) fn output_derivatives(
        &self,
        y: &Measurement,
        tau: f64,
        u: f64,
        h: Option<f64>,
        new_cycle: bool,
    ) -> Result<[f64; 2], LawError> {
        self.with_law(|law| match (self.settings.extrapolation, h) {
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
        })
    }

    /// The cycle that cost `q` ended at the step of length `h` ending at `t_end` (Model
    /// Exchange: at the event at `t_end`, h = None): the learner chooses the next cycle's gains
    /// (or the external ones are applied).
    pub(crate) fn end_cycle(
        &mut self,
        values: &Values,
        cycle: i32,
        q: f64,
        t_end: f64,
        h: Option<f64>,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let (s, l) = (&self.settings, &mut self.learner);
        let outcome = l
            .finish_cycle(s, t_end, q, h)
            .map_err(|e| StepError::Discard(format!("cycle {cycle}: {e}")))?;
        if log.events_enabled() {
            let by = if cycle == self.last_cycle {
                format!("clock cycle_reset (cycle {cycle})")
            } else {
                format!("cycle {} -> {cycle}", self.last_cycle)
            };
            log.event(&format!(
                "{by} at t = {} s: Q = {q}; candidate gains {}; applied {}{}",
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
            if let Err(why) = l.apply_external(s, gains) {
                if log.events_enabled() {
                    log.event(&format!("cycle {cycle}: external gains refused: {why}"));
                }
            }
        }
        self.last_cycle = cycle;
        Ok(())
    }

    /// The integral cost after a step and its integrand now ([`crate::cost::Cost::advance`]),
    /// refused when the step overflows a number of the state.
    fn next_integral(
        &self,
        new_cycle: bool,
        rate: f64,
        tau: f64,
        h: f64,
        t_end: f64,
    ) -> Result<(f64, f64), StepError> {
        let running = (!new_cycle).then_some((self.integral, self.rate_last));
        self.settings
            .cost
            .advance(running, rate, tau, h)
            .map_err(|overflow| {
                StepError::Discard(format!(
                    "a step of h = {} s to t = {} s overflows {overflow}",
                    Num(h),
                    Num(t_end)
                ))
            })
    }

    /// One step ending at `t_end` (see `Model::do_step`): end the cycle if `new_cycle`, then
    /// the voltage for the next step as the coupling requires, the cost integrand and the
    /// integral at `t_end`. Nothing changes unless everything succeeds (a cycle end changes
    /// the learner: the caller keeps a copy).
    fn step(
        &mut self,
        values: &Values,
        cycle: i32,
        new_cycle: bool,
        t_end: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<RefPoint, StepError> {
        let mut held = self.held.clone();
        let y = self.inputs(values, &mut held, log);
        if new_cycle {
            let q = self.finished_cycle_cost(&mut held, &y, h);
            self.end_cycle(values, cycle, q, t_end, Some(h), log)?;
        }
        let next = match self.coupling {
            Coupling::Derivatives => self.next_with_derivatives(&y, new_cycle, t_end, h)?,
            _ => self.next_held(&mut held, &y, new_cycle, t_end, h)?,
        };
        let r = self.settings.reference.at(next.tau);
        let z = law::tracking_error(&next.now, &r);
        let rate = self.settings.cost.rate(&z, next.u);
        let (integral, rate) = self.next_integral(new_cycle, rate, next.tau, h, t_end)?;
        self.held = held;
        self.commit(
            Commit {
                h,
                y,
                new_cycle,
                integral,
                rate,
                tau: next.tau,
                u: next.u,
                du: next.du,
                z,
            },
            log,
        );
        Ok(r)
    }

    /// A restored `boundary_start`: a controller state of its own (the same checks, its
    /// settings the parameter values), before a step of this state's length that reached its
    /// cycle's end, in the same cycle, holding no `boundary_start` itself, after a step that did
    /// not start a cycle, in Co-Simulation, with this state's learner and coupling (a step that
    /// ends no cycle changes neither, except the first step and the steps that still tell the
    /// order of the coupling). That the step ended at the state's time is
    /// [`Model::check_restored_time`]'s.
    fn check_boundary_start(&self, b: &BoundaryStart, settings: &Settings) -> Result<(), String> {
        let c = &b.before;
        if c.settings != *settings {
            return Err(format!(
                "boundary_start: the controller before the step that reached the cycle's end has \
                 settings that are not the parameter values: {}",
                settings::first_difference(settings, &c.settings)
            ));
        }
        c.check_state(settings)
            .map_err(|e| format!("boundary_start: {e}"))?;
        let settled = c.h_last.is_some() && !c.order_open;
        let why = if c.boundary_start.is_some() {
            "it holds a boundary_start itself"
        } else if self.model_exchange || c.model_exchange {
            "a Model Exchange state"
        } else if self.new_cycle_last {
            "the last step started a cycle"
        } else if !(b.t.is_finite() && b.h > 0.0 && b.h.is_finite()) || self.h_last != Some(b.h) {
            "its step is not the last step"
        } else if !c.reaches_cycle_end(b.t + b.h, b.h) {
            "its step does not reach the cycle's end"
        } else if c.last_cycle != self.last_cycle
            || c.cycle_started_at.to_bits() != self.cycle_started_at.to_bits()
        {
            "it is another cycle's"
        } else if settled && c.learner != self.learner {
            "its learner is not this state's"
        } else if settled && c.coupling != self.coupling {
            "its coupling is not this state's"
        } else {
            return Ok(());
        };
        Err(format!(
            "boundary_start (the controller before the step that reached the cycle's end): {why}"
        ))
    }

    /// Whether a step ending at `t_end` ends where the running cycle's reference does: within
    /// half a step of t_f after the cycle's start (the rule of [`Controller::check_cycle_boundary`]).
    pub(crate) fn reaches_cycle_end(&self, t_end: f64, h: f64) -> bool {
        let tf = self.settings.reference.cycle_time;
        (t_end - self.cycle_started_at - tf).abs() <= 0.5 * h
    }

    /// The clock cycle_reset in Co-Simulation Event Mode at `t`: the step that ended here
    /// done again from the controller before it, as a step that sees a new `cycle` does
    /// (the same code, so the same cycle end: cost, learner, safeguard, gains, reference,
    /// cost integral), with the inputs as set now. `cycle` stays the input's value.
    fn clock_cycle_end(
        &mut self,
        values: &mut Values,
        t: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let Some(start) = self.boundary_start.as_deref() else {
            let tf = self.settings.reference.cycle_time;
            return Err(StepError::Error(format!(
                "the clock cycle_reset at t = {} s is not at the end of a step that ends the running cycle (it \
                 started at {} s and lasts cycle_time = {} s, so it ends at {} s): activate it in the Event Mode \
                 after the step that ends at the cycle boundary",
                Num(t),
                Num(self.cycle_started_at),
                Num(tf),
                Num(self.cycle_started_at + tf)
            )));
        };
        if start.t + start.h != t {
            return Err(StepError::Error(format!(
                "the clock cycle_reset at t = {t:?} s: the step that reached the cycle's end ended at {:?} s",
                start.t + start.h
            )));
        }
        let mut c = start.before.clone();
        c.step_to(values, start.t, start.h, self.last_cycle, true, log)?;
        *self = c;
        Ok(())
    }

    /// One step from `t` to `t + h` (see `Model::do_step`), ending the running cycle at its
    /// end if `new_cycle` (then `cycle` is the new value of `last_cycle`): the step of a new
    /// `cycle` input, and the step the clock cycle_reset does again.
    fn step_to(
        &mut self,
        values: &mut Values,
        t: f64,
        h: f64,
        cycle: i32,
        new_cycle: bool,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let first = self.h_last.is_none();
        // A cycle end changes the learner, the first step and the test of the order the
        // coupling: keep a copy (plain data, once a cycle and over the first steps) to undo it
        // if the step fails. Any other step computes everything before it changes anything.
        let backup = (new_cycle || first || self.order_open).then(|| self.clone());
        if first {
            self.first_step(values, h, log);
        } else if self.order_open {
            self.test_order(values, new_cycle, h, t, log);
        }
        if new_cycle {
            self.check_cycle_boundary(t + h, h, log);
        }
        match self.step(values, cycle, new_cycle, t + h, h, log) {
            Ok(r) => {
                self.h_last = Some(h);
                self.after_set_du = None;
                if new_cycle {
                    // The multiple of cycle_time nearest the step's end (see check_cycle_boundary).
                    let tf = self.settings.reference.cycle_time;
                    let n = ((t + h - self.cycle_started_at) / tf).round().max(1.0);
                    self.cycle_started_at += n * tf;
                }
                self.warn_missed_cycle_end(t + h, h, log);
                self.check_diverging(values, t + h, h, log);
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

    /// The end of a successful step: nothing can fail from here on. The first step tells the
    /// sampled-data limit; gains applied at initialization that fail it stay for the first
    /// cycle, with a message.
    fn commit(&mut self, c: Commit, log: &dyn EventLog) {
        if let Err(why) = self.learner.observe_step(&self.settings, c.h) {
            if log.events_enabled() {
                log.event(&format!(
                    "the gains applied at initialization {} fail the safeguard's sampled-data limit at h = {} s: {why}; they stay for the first cycle",
                    self.learner.gains(),
                    Num(c.h)
                ));
            }
        }
        self.u_before = self.u;
        self.y_last = c.y;
        self.new_cycle_last = c.new_cycle;
        self.integral = c.integral;
        self.rate_last = c.rate;
        self.tau = c.tau;
        self.u = c.u;
        self.du = c.du;
        self.z_last = c.z.into();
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
        capabilities: fmi2_slave::Capabilities { can_interpolate_inputs: false, max_output_derivative_order: 2 },
        default_experiment: fmi2_slave::DefaultExperiment { start_time: 0.0, stop_time: 1.0, tolerance: 1e-10, step_size: 1e-5 },
        extra_log_categories: &[],
        documentation_html: documentation::DOCUMENTATION,
    };

    fn new(values: &Values) -> Self {
        // The start values are valid settings (a test says so); initialization replaces them
        // with the master's.
        let settings = Settings::from_values(values).expect("the start values are valid settings");
        let held = Held::new(&measurement(values), 0.0, &settings.model);
        Controller {
            learner: Learner::new(&settings, 0.0).expect("the start values are valid settings"),
            coupling: settings.coupling,
            settings,
            last_cycle: values.i(vr::CYCLE),
            tau: 0.0,
            z_last: [0.0; 3],
            integral: 0.0,
            rate_last: 0.0,
            u: 0.0,
            du: [0.0; 2],
            held,
            init_du: [0.0; 2],
            h_last: None,
            after_set_du: None,
            y_last: measurement(values),
            u_before: 0.0,
            new_cycle_last: false,
            missed_cycle_end: false,
            order_open: false,
            cycle_started_at: 0.0,
            off_boundary_warned: false,
            diverging_warned: false,
            model_exchange: false,
            me_event_inputs: None,
            boundary_start: None,
        }
    }

    fn initialize(&mut self, values: &mut Values, start_time: f64) -> Result<(), String> {
        let parameters = Parameters::from_values(values);
        let settings = Settings::from_parameters(&parameters, values).map_err(|e| e.to_string())?;
        let mut learner = Learner::new(&settings, start_time)?;
        // The plant resets to the state it starts in: the inputs now.
        learner.set_reset(values.r(vr::X), values.r(vr::V));
        if learner.is_external() {
            // A refusal keeps the nominal gains and is reported in the outputs.
            let _ = learner.apply_external(&settings, settings::external_gains(&parameters));
        }
        self.settings = settings;
        self.learner = learner;
        self.last_cycle = values.i(vr::CYCLE);
        self.tau = 0.0;
        self.integral = 0.0;
        let y = measurement(values);
        let r = settings.reference.at(0.0);
        let u = self
            .with_law(|law| law.u(0.0, &y))
            .map_err(|e| format!("at the initial inputs ({y}): {e}"))?;
        let z = law::tracking_error(&y, &r);
        self.u = u;
        self.z_last = z.into();
        // Only the integral cost keeps its integrand (see `next_integral`).
        self.rate_last = match settings.cost.kind {
            CostKind::Integral => {
                let rate = settings.cost.rate(&z, u);
                if !rate.is_finite() {
                    return Err(format!(
                        "the integral cost's integrand at the initial inputs ({y}) is {rate}"
                    ));
                }
                rate
            }
            CostKind::Terminal => 0.0,
        };
        // Only coupling 1 forwards derivatives; a held coupling (and the automatic one, which
        // ends in one) outputs 0, so that a master that forwards them holds u all the same.
        self.du = if settings.coupling == Coupling::Derivatives {
            self.output_derivatives(&y, 0.0, u, None, false)
                .map_err(|e| e.to_string())?
        } else {
            [0.0; 2]
        };
        // The first step's value is the law at the initial inputs in every coupling: the step
        // is not known before the first doStep (docs/design.md, "Masters that hold the
        // voltage"); the held law starts from these inputs as the plant's reset state.
        self.coupling = settings.coupling;
        self.held = Held::new(&y, u, &settings.model);
        self.init_du = self.du;
        self.h_last = None;
        self.after_set_du = None;
        self.y_last = y;
        self.u_before = 0.0;
        self.new_cycle_last = false;
        self.missed_cycle_end = false;
        self.order_open = false;
        self.cycle_started_at = start_time;
        self.off_boundary_warned = false;
        self.diverging_warned = false;
        self.model_exchange = false;
        self.me_event_inputs = None;
        self.boundary_start = None;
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
        let previous = self.boundary_start.take();
        // A step that reaches the cycle's end with no new `cycle`: keep the controller before
        // it for the clock cycle_reset (once a cycle).
        let start = (!new_cycle && self.reaches_cycle_end(t + h, h)).then(|| {
            Box::new(BoundaryStart {
                before: self.clone(),
                t,
                h,
            })
        });
        match self.step_to(values, t, h, cycle, new_cycle, log) {
            Ok(()) => {
                self.boundary_start = start;
                Ok(())
            }
            Err(e) => {
                self.boundary_start = previous;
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
    /// learner consistent with them (see [`Learner::check_restored`]), its own numbers finite
    /// and in range, and its outputs what it computes.
    fn check_restored(&self, values: &Values, initialized: bool) -> Result<Values, String> {
        let mut derived = values.clone();
        if !initialized {
            return Ok(derived);
        }
        let settings = Settings::from_values(values).map_err(|e| e.to_string())?;
        if settings != self.settings {
            return Err(format!(
                "the controller's settings are not its parameter values: {}",
                settings::first_difference(&self.settings, &settings)
            ));
        }
        self.check_state(&settings)?;
        if let Some(b) = &self.boundary_start {
            self.check_boundary_start(b, &settings)?;
        }
        let r = settings.reference.at(self.tau);
        self.write_outputs(&mut derived, &r);
        Ok(derived)
    }

    /// Only a Model Exchange instance runs the cycle on the importer's time.
    fn check_restored_interface(&self, model_exchange: bool) -> Result<(), String> {
        if (self.model_exchange || self.me_event_inputs.is_some()) && !model_exchange {
            return Err("a Co-Simulation state with the controller's Model Exchange flag".into());
        }
        Ok(())
    }

    /// The step a restored `boundary_start` was saved before ended at the state's time `t`
    /// (the clock `cycle_reset` does that step again and refuses any other time).
    fn check_restored_time(&self, t: f64) -> Result<(), String> {
        match &self.boundary_start {
            Some(b) if (b.t + b.h).to_bits() != t.to_bits() => Err(format!(
                "boundary_start: the step that reached the cycle's end ends at {:?} s, the state's \
                 time is {t:?} s",
                b.t + b.h
            )),
            _ => Ok(()),
        }
    }

    // Model Exchange: see crate::model_exchange.
    const MODEL_EXCHANGE: Option<fmi2_slave::ModelExchange> = Some(fmi2_slave::ModelExchange {
        event_indicators: 0,
    });

    fn me_states(&self, x: &mut [f64]) {
        x[0] = self.integral;
    }

    fn me_set_states(&mut self, x: &[f64]) {
        self.integral = x[0];
    }

    fn me_derivatives(&self, values: &Values, t: f64, dx: &mut [f64]) -> Result<(), String> {
        dx[0] = self.me_cost_rate(values, t)?;
        Ok(())
    }

    fn me_values(&self, values: &mut Values, t: f64) -> Result<(), String> {
        self.me_outputs(values, t)
    }

    fn me_enter_event_mode(&mut self, values: &Values, _t: f64) {
        self.me_event_inputs = Some(measurement(values));
    }

    fn me_event(
        &mut self,
        values: &mut Values,
        t: f64,
        log: &dyn EventLog,
    ) -> Result<fmi2_slave::EventInfo, StepError> {
        self.me_discrete_update(values, t, false, log)
    }

    const CLOCKS: &'static [Clock] = CLOCKS;

    /// FMI 3.0 Event Mode with `cycle_reset` active: the end of the running cycle, as a new
    /// `cycle` input ends it. Co-Simulation: after the step that reached the cycle's end, that
    /// step done again as one that sees a new `cycle` ([`Controller::clock_cycle_end`]). Model
    /// Exchange: the cycle end at this event ([`crate::model_exchange`]). At the instant a cycle
    /// started (initialization, or a `cycle` input that changed in the step ending here: the
    /// two paths at once) the clock ends nothing more. Without the clock: the outputs follow
    /// the inputs as set ([`Model::outputs_after_set`]).
    fn clock_event(
        &mut self,
        values: &mut Values,
        active: &[Vr],
        t: f64,
        log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        if let Some(&other) = active.iter().find(|&&c| c != CYCLE_RESET) {
            return Err(StepError::Error(format!(
                "value reference {other} is not a clock of this model"
            )));
        }
        let tf = self.settings.reference.cycle_time;
        let started_now =
            (t - self.cycle_started_at).abs() <= crate::model_exchange::BOUNDARY_TOLERANCE * tf;
        if active.is_empty() || started_now {
            if !active.is_empty() && log.events_enabled() {
                log.event(&format!(
                    "clock cycle_reset at t = {} s: the running cycle started at this instant, nothing more ends",
                    Num(t)
                ));
            }
            self.outputs_after_set(values).map_err(StepError::Error)?;
            return Ok(EventInfo::default());
        }
        if self.model_exchange {
            return self.me_discrete_update(values, t, true, log);
        }
        self.clock_cycle_end(values, t, log)?;
        Ok(EventInfo::default())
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
        let r = self.settings.reference.at(tau);
        let z = law::tracking_error(&y, &r);
        if self.coupling == Coupling::Derivatives {
            let u = self
                .with_law(|law| law.u(tau, &y))
                .map_err(|e| format!("the control law at the inputs as set ({y}): {e}"))?;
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
