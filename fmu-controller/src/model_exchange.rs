//! The controller as FMI 2.0 Model Exchange, from the same [`Controller`] and variable table
//! as Co-Simulation (the `me_*` methods of [`fmi2_slave::Model`] call these).
//!
//! - **u is a direct feedthrough** of the inputs x, v, acc, i and of time: the law of
//!   coupling 1, eq. `example_u`, at the inputs and the reference time τ = t − t_start of the
//!   running cycle (the `coupling` parameter and the held-voltage planning of Co-Simulation do
//!   nothing here: the importer's solver sees the law itself). The plant's outputs do not depend
//!   on u, so the loop has no algebraic loop.
//! - **One continuous state**, `cost_integral`: with `cost_kind` = 2 the integral of the cost's
//!   integrand C1 z1² + C2 z2² + C3 z3² + C_u u² over the running cycle (eq. `cost_function2`),
//!   its derivative the integrand; with `cost_kind` = 1 it stays 0 (derivative 0).
//! - **The cycle's end is a time event** the controller announces (nextEventTime = t_start +
//!   t_f, t_f = `cycle_time`). At it the controller takes Q (`cost_kind` 1: the terminal cost of
//!   eq. `cost_function_example` from the inputs at the event, as they were at
//!   fmi2EnterEventMode, before the event iteration passes the plant's reset state on, and the
//!   reference at t_f; 2: the continuous state), learns, installs the next gains through the safeguard
//!   ([`Controller::end_cycle`], the same code as a Co-Simulation cycle boundary) and restarts
//!   its reference (and the integral) at the event time.
//! - **The `cycle` input is discrete**: a new value set in Event Mode also ends the cycle
//!   there (as in Co-Simulation, with Q from the inputs at that event and the reference at its
//!   τ), unless the cycle started at this very event instant (the controller's own time event
//!   and the counter's change of `cycle` at the same boundary end one cycle, in whichever order
//!   the importer handles them: the new value is then only taken as the running counter).

use fmi2_slave::{EventInfo, EventLog, Num, StepError, Values};

use crate::controller::{measurement, Controller};
use crate::cost::CostKind;
use crate::law::{self, Measurement};
use crate::reference::RefPoint;
use crate::variables::vr;

/// A time within this fraction of t_f of the announced cycle end counts as the end (the
/// importer may step to the event time in its own rounding), and a reference time that far
/// beyond t_f as t_f.
pub const BOUNDARY_TOLERANCE: f64 = 1e-9;

/// What the law computes at time `t` from the inputs.
struct AtTime {
    y: Measurement,
    r: RefPoint,
    u: f64,
    z: nalgebra::Vector3<f64>,
}

impl Controller {
    /// The reference time of the running cycle at time `t`: t − t_start, at least 0, and t_f
    /// within [`BOUNDARY_TOLERANCE`] beyond it (past that the reference holds, as in
    /// Co-Simulation).
    fn me_tau(&self, t: f64) -> f64 {
        let tf = self.settings.reference.cycle_time;
        let tau = (t - self.cycle_started_at).max(0.0);
        if tau > tf && tau <= tf * (1.0 + BOUNDARY_TOLERANCE) {
            tf
        } else {
            tau
        }
    }

    /// The law at time `t` and the inputs in `values` (eq. `example_u` with the gains in force).
    fn me_law(&self, values: &Values, t: f64) -> Result<AtTime, String> {
        let y = measurement(values);
        let tau = self.me_tau(t);
        let r = self.settings.reference.at(tau);
        let u = self.with_law(|law| law.u(tau, &y)).map_err(|e| {
            format!(
                "the control law at the inputs ({y}), tau = {} s: {e}",
                Num(tau)
            )
        })?;
        let z = law::tracking_error(&y, &r);
        Ok(AtTime { y, r, u, z })
    }

    /// d(cost_integral)/dt at time `t`: the integral cost's integrand (0 with the terminal cost).
    pub(crate) fn me_cost_rate(&self, values: &Values, t: f64) -> Result<f64, String> {
        let cost = &self.settings.cost;
        if cost.kind != CostKind::Integral {
            return Ok(0.0);
        }
        let a = self.me_law(values, t)?;
        let rate = cost.rate(&a.z, a.u);
        if rate.is_finite() {
            Ok(rate)
        } else {
            Err(format!(
                "the integral cost's integrand at the inputs ({}) is {rate}",
                a.y
            ))
        }
    }

    /// Every output at time `t` for the inputs in `values` and the continuous state.
    pub(crate) fn me_outputs(&self, values: &mut Values, t: f64) -> Result<(), String> {
        let a = self.me_law(values, t)?;
        let rate = match self.settings.cost.kind {
            CostKind::Integral => self.settings.cost.rate(&a.z, a.u),
            CostKind::Terminal => 0.0,
        };
        crate::outputs::write(values, &self.learner, a.u, &a.z.into(), &a.r);
        values.set_r(vr::COST_INTEGRAL, self.integral);
        values.set_r(vr::DER_COST_INTEGRAL, rate);
        Ok(())
    }

    /// The announced end of the running cycle [s].
    pub fn me_cycle_end(&self) -> f64 {
        self.cycle_started_at + self.settings.reference.cycle_time
    }

    /// fmi2NewDiscreteStates at `t`: the end of the cycle at its time event or at a new `cycle`
    /// input (see the module), and the next time event. `clock`: the FMI 3.0 clock
    /// cycle_reset is active, which ends the cycle as a new `cycle` does.
    pub(crate) fn me_discrete_update(
        &mut self,
        values: &mut Values,
        t: f64,
        clock: bool,
        log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        let tf = self.settings.reference.cycle_time;
        let cycle = values.i(vr::CYCLE);
        let changed = cycle != self.last_cycle || clock;
        let reached = t >= self.me_cycle_end() - BOUNDARY_TOLERANCE * tf;
        let started_now = t <= self.cycle_started_at;
        let mut info = EventInfo::default();
        if (changed || reached) && !started_now {
            let cost = self.settings.cost;
            let q = match cost.kind {
                CostKind::Terminal => {
                    // The inputs before the event: a master may pass the plant's reset state on
                    // before it calls this.
                    let y = self.me_event_inputs.unwrap_or_else(|| measurement(values));
                    let tau = if reached { tf } else { self.me_tau(t) };
                    cost.quadratic(&law::tracking_error(&y, &self.settings.reference.at(tau)))
                }
                CostKind::Integral => self.integral,
            };
            if !reached && !self.off_boundary_warned {
                self.off_boundary_warned = true;
                log.warning(&format!(
                    "the cycle input changed to {cycle} at t = {} s, {} s into the running cycle, not at its end \
                     t_f = {} s: the cycle ends here all the same; said once per instance",
                    Num(t),
                    Num(t - self.cycle_started_at),
                    Num(tf)
                ));
            }
            // The learner changes only if everything succeeds.
            let backup = self.clone();
            if let Err(e) = self.end_cycle(values, cycle, q, t, None, log) {
                *self = backup;
                return Err(e);
            }
            self.cycle_started_at = t;
            info.values_of_continuous_states_changed = self.integral != 0.0;
            self.integral = 0.0;
        } else if changed {
            // The cycle started at this event: the new counter only.
            self.last_cycle = cycle;
        }
        self.model_exchange = true;
        info.next_event_time = Some(self.me_cycle_end());
        // The layer recomputes the outputs ([`Controller::me_outputs`]) at the next get.
        Ok(info)
    }
}
