//! The cycle counter FMU (`cycle_counter`): the `cycle` input of the plant and the controller
//! as the output of a third FMU, so that a co-simulation engine's system is nothing but
//! connections (docs/design.md, "Masters that hold the voltage").
//!
//! Both FMUs end a cycle in the doStep that first sees a new `cycle` value, and the plant
//! resets at the END of that step: the step that ends at the boundary k·T must see k. A value
//! this FMU outputs at communication point t reaches the others' doStep from t when the master
//! is Jacobi (libcosim, Ecos, fmpy's simulate_ssp: the outputs of t are the inputs of the
//! steps from t), or from t − h when the master steps this FMU first and passes its outputs on
//! at once (Gauss–Seidel, counter first). So the counter looks ahead by `lead_steps` steps:
//!
//!   cycle(t) = ⌊(t + (lead_steps + ½)·h) / T⌋
//!
//! with h the last communication step (at initialization, before any step, h = 0) and
//! T = `cycle_time`. `lead_steps` = 1 for a
//! Jacobi master (the default), 0 for a Gauss–Seidel master that steps the counter first. The
//! half step absorbs the engines' rounding of t (Ecos sums h, libcosim's h wobbles in the last
//! bits: both measured in docs/design.md).

// `!(x > 0.0)` and `!(q <= bound)` are how a NaN is refused along with the values out of range
// (every comparison with a NaN is false); `partial_cmp` would hide that.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use fmi2_slave::{
    Capabilities, Clock, DefaultExperiment, EventInfo, EventLog, InputPolynomial, Model,
    ModelExchange, ModelInfo, Num, StepError, Values, Variable, Vr,
};
use serde::{Deserialize, Serialize};

fmi2_slave::variables! {
    /// The counter's parameters, as the master set them.
    parameters Parameters {
        CYCLE_TIME cycle_time: Real = Variable::parameter(
            VR,
            "cycle_time",
            1.0,
            "s",
            "Cycle length T: the same value as the controller's cycle_time (the paper's t_f), 1 ms to 1e4 s",
        )
        .with_min(CYCLE_TIME_MIN)
        .with_max(CYCLE_TIME_MAX);
        LEAD_STEPS lead_steps: Integer = Variable::parameter_integer(
            VR,
            "lead_steps",
            1,
            "How many communication steps ahead of the boundary the counter changes: 1 for a Jacobi master \
             (libcosim, Ecos, fmpy's simulate_ssp: the default), 0 for a Gauss-Seidel master that steps this FMU \
             first and passes its output on before the others step",
        )
        .with_min(0.0)
        .with_max(1.0);
    }
    others {
        CYCLE = Variable::output_integer(
            VR,
            "cycle",
            "The cycle counter for the plant's and the controller's cycle inputs: floor((t + (lead_steps + 1/2) h) / \
             cycle_time) at communication point t, h the last communication step; in Model Exchange floor(t / cycle_time), \
             changing at time events at the cycle boundaries",
        )
        .initially_depends_on(&[vr::CYCLE_TIME]);
    }
}

/// The value reference of the output clock `cycle_tick` (FMI 3.0 only): after the variables.
pub const CYCLE_TICK: Vr = VARIABLES.len() as Vr;

/// The counter's clocks (FMI 3.0 only; FMI 2.0 has the Int32 output `cycle` alone).
const CLOCKS: &[Clock] = &[Clock::output_triggered(
    CYCLE_TICK,
    "cycle_tick",
    "FMI 3.0 Co-Simulation: ticks at the end of the fmi3DoStep that ends at a cycle boundary k*cycle_time (the \
     step whose end is within half a step of it), which then returns eventHandlingNeeded = true; active in the \
     Event Mode that follows until fmi3UpdateDiscreteStates. For the plant's and the controller's input clocks \
     cycle_reset; the Int32 output 'cycle' still counts, for importers without clocks (lead_steps does not \
     move the tick)",
)];

/// The declared range of `cycle_time` [s], the controller's too (a test compares them): a
/// cycle of at least 1 ms (the reference's jerk 60 x_f / t_f³ and the voltage that follows it
/// grow as 1/t_f³: about 620 V at 1 ms with the default stroke, 6.2e20 V at 1 ns) and at most
/// 1e4 s (the counter of a run of years still fits an fmi2Integer).
pub const CYCLE_TIME_MIN: f64 = 1e-3;
pub const CYCLE_TIME_MAX: f64 = 1e4;

const DOCUMENTATION: &str = r#"
<h2>Cycle counter</h2>
<p>Outputs the counter that the plant (em_actuator) and the controller (mes_controller) take as
their input <code>cycle</code>, so that a co-simulation engine's system is three FMUs and
connections only.</p>
<p>At communication point t the output is floor((t + (lead_steps + 1/2) h) / cycle_time), h the
last communication step. The plant and the controller end a cycle in the doStep that first sees
a new value, and the plant resets at the end of that step, so the step that ends at the cycle
boundary must see the new value. Under a Jacobi master (libcosim, Ecos, fmpy's simulate_ssp)
the value output at t is the others' input for their step from t: lead_steps = 1 (default).
Under a Gauss-Seidel master that steps this FMU first and passes its output on before the
others step from t, the value output at t + h is their input for the step from t:
lead_steps = 0. Set cycle_time to the controller's cycle_time; choose a communication step that
divides it.</p>
<h2>Model Exchange</h2>
<p>Instantiated as fmi2ModelExchange the counter has no continuous states and announces every
cycle boundary as a time event: fmi2NewDiscreteStates at time t sets the output to
floor(t / cycle_time) (t within 1e-9 of a cycle of a boundary counts as the boundary, so that
the importer's rounding of k·cycle_time does not matter) and returns nextEventTime =
(output + 1)·cycle_time. The plant and the controller take the new value at the same event:
<code>lead_steps</code> is the Co-Simulation look-ahead and does nothing in Model Exchange.</p>
"#;

/// In Model Exchange a time within this fraction of a cycle before a boundary counts as the
/// boundary (the importer computes k·T in its own rounding).
pub const BOUNDARY_TOLERANCE: f64 = 1e-9;

/// The counter as the FMI layer sees it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Counter {
    cycle_time: f64,
    lead_steps: i32,
    /// The time and the step of the counter's output: the end of the last step and its length
    /// (at initialization the start time and 0).
    at: (f64, f64),
    /// Model Exchange: the counter set at the last event (`None` in Co-Simulation).
    #[serde(default)]
    event_cycle: Option<i32>,
}

impl Counter {
    /// The counter at FMU time `t` after a step of `h` (0 before the first step).
    pub fn cycle_at(&self, t: f64, h: f64) -> Result<i32, String> {
        let c = ((t + (self.lead_steps as f64 + 0.5) * h) / self.cycle_time).floor();
        if !(c.is_finite() && c >= i32::MIN as f64 && c <= i32::MAX as f64) {
            return Err(format!(
                "the cycle counter {} at t = {} s with cycle_time = {} s does not fit an fmi2Integer",
                Num(c),
                Num(t),
                Num(self.cycle_time)
            ));
        }
        Ok(c as i32)
    }

    /// FMI 3.0 Co-Simulation: the last step [t − h, t] ended at a cycle boundary k·T, i.e.
    /// k·T lies in (t − h/2, t + h/2] (the step whose end is nearest the boundary, whatever
    /// the importer's rounding of t; independent of `lead_steps`, which moves only `cycle`).
    pub fn step_ended_cycle(&self) -> bool {
        let (t, h) = self.at;
        if self.event_cycle.is_some() || !(h > 0.0) {
            return false;
        }
        let k = |s: f64| (s / self.cycle_time).floor();
        k(t + 0.5 * h) != k(t - 0.5 * h)
    }

    /// Model Exchange: the counter at an event at time `t`, floor(t/T) with a boundary within
    /// [`BOUNDARY_TOLERANCE`] of a cycle counted as reached.
    pub fn cycle_at_event(&self, t: f64) -> Result<i32, String> {
        let c = (t / self.cycle_time + BOUNDARY_TOLERANCE).floor();
        if !(c.is_finite() && c >= i32::MIN as f64 && c < i32::MAX as f64) {
            return Err(format!(
                "the cycle counter {} at t = {} s with cycle_time = {} s does not fit an fmi2Integer",
                Num(c),
                Num(t),
                Num(self.cycle_time)
            ));
        }
        Ok(c as i32)
    }
}

impl Model for Counter {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "cycle_counter",
        model_name: "cycle_counter",
        description: "Cycle counter of the MES auto-tuning loop: outputs the plant's and the controller's cycle input, \
                      changing in time for the step that ends at each cycle boundary",
        author: "MES auto-tuning project",
        version: env!("CARGO_PKG_VERSION"),
        variables: VARIABLES,
        capabilities: Capabilities { can_interpolate_inputs: false, max_output_derivative_order: 0 },
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, tolerance: 1e-10, step_size: 1e-5 },
        extra_log_categories: &[],
        documentation_html: DOCUMENTATION,
    };

    fn new(values: &Values) -> Self {
        let p = Parameters::from_values(values);
        Counter {
            cycle_time: p.cycle_time,
            lead_steps: p.lead_steps,
            at: (0.0, 0.0),
            event_cycle: None,
        }
    }

    fn initialize(&mut self, values: &mut Values, start_time: f64) -> Result<(), String> {
        let p = Parameters::from_values(values);
        if !(p.cycle_time > 0.0 && p.cycle_time.is_finite()) {
            return Err(format!(
                "cycle_time = {} s must be positive and finite",
                Num(p.cycle_time)
            ));
        }
        self.cycle_time = p.cycle_time;
        self.lead_steps = p.lead_steps;
        self.at = (start_time, 0.0);
        self.event_cycle = None;
        values.set_i(vr::CYCLE, self.cycle_at(start_time, 0.0)?);
        Ok(())
    }

    fn check_restored(&self, values: &Values, initialized: bool) -> Result<Values, String> {
        let mut derived = values.clone();
        if initialized {
            let p = Parameters::from_values(values);
            if !(p.cycle_time > 0.0 && p.cycle_time.is_finite()) {
                return Err(format!("cycle_time = {} s", fmi2_slave::Num(p.cycle_time)));
            }
            if self.cycle_time.to_bits() != p.cycle_time.to_bits()
                || self.lead_steps != p.lead_steps
            {
                return Err(format!(
                    "the model's cycle_time, lead_steps = {}, {} are not its parameter values {}, {}",
                    Num(self.cycle_time),
                    self.lead_steps,
                    Num(p.cycle_time),
                    p.lead_steps
                ));
            }
            let (t, h) = self.at;
            if !(t.is_finite() && h.is_finite() && h >= 0.0) {
                return Err(format!("the counter's last step ({}, {})", Num(t), Num(h)));
            }
            match self.event_cycle {
                None => derived.set_i(vr::CYCLE, self.cycle_at(t, h)?),
                Some(c) => {
                    if h != 0.0 || c != self.cycle_at_event(t)? {
                        return Err(format!(
                            "the counter {c} of the event at t = {} s is not floor(t / cycle_time)",
                            Num(t)
                        ));
                    }
                    derived.set_i(vr::CYCLE, c);
                }
            }
        }
        Ok(derived)
    }

    const MODEL_EXCHANGE: Option<ModelExchange> = Some(ModelExchange {
        event_indicators: 0,
    });

    const CLOCKS: &'static [Clock] = CLOCKS;

    /// `cycle_tick` ticks at the end of the step that ends a cycle ([`Counter::step_ended_cycle`]).
    fn output_clock_active(&self, clock: Vr) -> bool {
        clock == CYCLE_TICK && self.step_ended_cycle()
    }

    /// A time event at every cycle boundary.
    fn me_event(
        &mut self,
        values: &mut Values,
        t: f64,
        log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        let c = self.cycle_at_event(t).map_err(StepError::Error)?;
        let last = values.i(vr::CYCLE);
        if c != last && log.events_enabled() {
            log.event(&format!(
                "cycle {last} -> {c} at the time event t = {}",
                Num(t)
            ));
        }
        values.set_i(vr::CYCLE, c);
        self.at = (t, 0.0);
        self.event_cycle = Some(c);
        Ok(EventInfo {
            next_event_time: Some((c as f64 + 1.0) * self.cycle_time),
            ..EventInfo::default()
        })
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        _inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let c = self.cycle_at(t + h, h).map_err(StepError::Error)?;
        let last = values.i(vr::CYCLE);
        if c != last && log.events_enabled() {
            log.event(&format!("cycle {last} -> {c} at t = {}", Num(t + h)));
        }
        values.set_i(vr::CYCLE, c);
        self.at = (t + h, h);
        Ok(())
    }
}
