//! What the controller tells of the master and of the loop, beyond computing u: the first
//! doStep's reading of the master (the automatic coupling's order, inputs that are not one step
//! from initialization, a step too long for a held voltage), the test of the order over the
//! first cycle, a cycle input off the reference's end or missing, and a loop that diverges.
//! Each is an fmi2Warning (shown with logging off) or a logEvents line, said once.

use fmi2_slave::{EventLog, Num, Values};

use crate::controller::{measurement, Controller};
use crate::coupling::{self, Coupling, FirstInputs};
use crate::held;
use crate::law::Measurement;
use crate::variables::vr;

impl Controller {
    /// A step that ends more than half a step past the reference's end with no change of
    /// `cycle`: the master raises no cycle event (the input left unconnected, or a counter
    /// with another period), so the cycle's cost is never taken and nothing is learned. Said
    /// once per instance, with the fix.
    pub(crate) fn warn_missed_cycle_end(&mut self, t_end: f64, h: f64, log: &dyn EventLog) {
        let tf = self.settings.reference.cycle_time;
        if self.missed_cycle_end || self.tau <= tf + 0.5 * h {
            return;
        }
        self.missed_cycle_end = true;
        log.warning(&format!(
            "at t = {} s the reference ended {} s ago (cycle_time = {} s) and the input 'cycle' has not \
             changed: no cycle cost is taken and nothing is learned; connect cycle_counter.cycle (or a \
             counter of your own, incremented for the step that ends at each multiple of cycle_time) to \
             'cycle' of both FMUs (FMI 3.0: or activate their clock cycle_reset in the Event Mode after that \
             step)",
            Num(t_end),
            Num(self.tau - tf),
            Num(tf)
        ));
    }

    /// The first doStep: what its inputs show of the master ([`coupling::first_inputs`]). The
    /// automatic mode takes the order they show (Jacobi if they cannot show it) and tests it
    /// at the next doSteps; a coupling set explicitly that they contradict is warned about.
    /// Inputs that are not the plant's state at initialization nor one step from it (no
    /// initial exchange, a plant started elsewhere) become the controller's reset state, with
    /// a warning naming both. A step too long for a held voltage is warned about.
    pub(crate) fn first_step(&mut self, values: &Values, h: f64, log: &dyn EventLog) {
        let y = measurement(values);
        let y0 = *self.held.reset_state();
        let first = match coupling::first_inputs(
            &self.settings.model,
            &y0,
            self.held.u_run,
            self.init_du,
            &y,
            h,
        ) {
            // The inputs at initialization (`y0`, the held law's reset state until this step) are
            // not the start values: the master did exchange, and inputs off the prediction are
            // the prediction's error (a long step, a fast plant at the bounds), not a plant the
            // controller has not seen.
            FirstInputs::Unexplained { .. } if y0 != crate::variables::start_inputs() => {
                FirstInputs::Stepped { extrapolated: None }
            }
            f => f,
        };
        if self.coupling == Coupling::Auto {
            let taken = match first {
                FirstInputs::Stepped { .. } => Coupling::GaussSeidelHeld,
                FirstInputs::Unexplained { .. } => self.unexplained_order(&y0, &y, h),
                _ => Coupling::Jacobi,
            };
            self.coupling = taken;
            // All 0 only a Jacobi master passes, a stepped plant only a plant-first one.
            self.order_open = matches!(
                first,
                FirstInputs::Unchanged | FirstInputs::Unexplained { .. }
            ) && h <= coupling::LONGEST_TESTED_STEP;
            if log.events_enabled() {
                log.event(&Coupling::decision(first, taken, self.order_open));
            }
        } else {
            let seen = match first {
                FirstInputs::Stepped { extrapolated: None }
                    if self.coupling == Coupling::Jacobi =>
                {
                    Some(Coupling::GaussSeidelHeld)
                }
                f => f.coupling(),
            };
            if let Some(why) =
                seen.and_then(|s| self.coupling.mismatch(s, "the first doStep's inputs"))
            {
                log.warning(&why);
            }
            self.order_open = self.coupling != Coupling::Derivatives
                && seen.is_none()
                && h <= coupling::LONGEST_TESTED_STEP;
        }
        if let FirstInputs::Unexplained { residual } = first {
            log.warning(&format!(
                "the first doStep's inputs ({y}) are neither the inputs at initialization ({y0}, the start values \
                 unless the master set them) nor one step from them (the coil current is {} A off): the master \
                 passed no plant outputs in Initialization Mode and the plant does not start where the start \
                 values say; the first step ran with u = {} V computed from those start values. The controller \
                 takes these inputs as the plant's state and its reset state, but the first step's voltage has \
                 kicked the plant off the continuous loop, and the error dynamics take the kick out only over \
                 the cycle. To avoid it, pass the plant's x, v, acc, i to the controller in Initialization Mode, \
                 or set the controller's start values of x, v, acc, i to the plant's initial outputs",
                Num(residual),
                Num(self.held.u_run)
            ));
            let mut held = self.held.clone();
            let start = self.with_law(|law| held.take_first_inputs(law, &y, self.coupling, h));
            self.held = held;
            self.learner.set_reset(start.x, start.v);
        }
        if self.coupling != Coupling::Derivatives {
            let limit = held::largest_step(&self.settings.model);
            if h > limit {
                log.warning(&format!(
                    "h = {} s is longer than the {} s up to which a held voltage keeps this plant within the \
                     project's accuracy (5e-3 of range of the continuous loop; the spring's period sets it, \
                     docs/design.md \"The communication step\"): use a step of at most {} s, or a master that \
                     passes u's output derivatives with coupling = 1",
                    Num(h),
                    Num(limit),
                    Num(limit)
                ));
            }
        }
    }

    /// The order to take for first inputs `y` that are not one step from the inputs at
    /// initialization `y0`, until the next inputs tell: x and v change over a step by about
    /// v·h whatever the voltage, so when only the current (and acc) of the plant's start differ
    /// from the start values (a plant whose spring balances another current), the inputs
    /// themselves (Jacobi: the plant has not stepped) or the state one step back from them
    /// (plant first) sit on the start values' x and v, by orders of magnitude. Otherwise
    /// Jacobi (fmpy's simulate_ssp and most simple masters).
    fn unexplained_order(&self, y0: &Measurement, y: &Measurement, h: f64) -> Coupling {
        let back = self.with_law(|law| law.back_over_held(y, self.held.u_run, h));
        let off = |m: &Measurement| (m.x - y0.x).abs() + (m.v - y0.v).abs() * h;
        if 100.0 * off(&back) <= off(y) {
            Coupling::GaussSeidelHeld
        } else {
            Coupling::Jacobi
        }
    }

    /// A doStep of the first cycle in a held coupling whose order is not yet confirmed: the
    /// transition from the last doStep's inputs to these ([`coupling::transition`]). A reset
    /// ends the test (across it the inputs are not one step apart), warned if undecided.
    pub(crate) fn test_order(
        &mut self,
        values: &Values,
        new_cycle: bool,
        h: f64,
        t: f64,
        log: &dyn EventLog,
    ) {
        if new_cycle || self.new_cycle_last {
            // Across the reset the inputs are not one step apart; the first cycle is over.
            self.order_open = false;
            if self.settings.coupling == Coupling::Auto {
                log.warning(&format!(
                    "coupling 4 (automatic): over the first cycle the inputs did not tell whether the master \
                     steps the plant first or both FMUs in parallel (Jacobi); kept {}. If the loop \
                     misbehaves set coupling to 2 (Jacobi) or 3 (plant first)",
                    self.coupling.name()
                ));
            }
            return;
        }
        let y = measurement(values);
        // Jacobi: the last inputs to these span the previous step; plant first, this one.
        let h_before = self.h_last.unwrap_or(h);
        let Some(seen) = coupling::transition(
            &self.settings.model,
            &self.y_last,
            self.u_before,
            self.u,
            &y,
            h_before,
            h,
        ) else {
            return;
        };
        self.order_open = false;
        if seen == self.coupling {
            if log.events_enabled() && self.settings.coupling == Coupling::Auto {
                log.event(&format!(
                    "coupling 4 (automatic): the inputs at t = {} s confirm {}",
                    Num(t),
                    seen.name()
                ));
            }
        } else if self.settings.coupling == Coupling::Auto {
            if log.events_enabled() {
                log.event(&format!(
                    "coupling 4 (automatic): the inputs at t = {} s show {}, not {}: switched",
                    Num(t),
                    seen.name(),
                    self.coupling.name()
                ));
            }
            self.coupling = seen;
            self.held.switch_order();
        } else if let Some(why) = self.coupling.mismatch(
            seen,
            &format!(
                "the inputs of the doSteps at t = {} s and {} s",
                Num(t - h_before),
                Num(t)
            ),
        ) {
            log.warning(&why);
        }
    }

    /// A step that sees a new `cycle` ends the running cycle; it should end where the
    /// reference ends, within half a step of a multiple of cycle_time after the cycle start
    /// (`cycle_started_at` keeps that multiple, not the step's end, so a step that does not
    /// divide cycle_time drifts nothing). One that does not (a counter with the wrong lead for
    /// the master's order, or another period) is said once, with the fix for this master.
    pub(crate) fn check_cycle_boundary(&mut self, t_end: f64, h: f64, log: &dyn EventLog) {
        let tf = self.settings.reference.cycle_time;
        let elapsed = t_end - self.cycle_started_at;
        let off = elapsed - tf;
        if self.off_boundary_warned || off.abs() <= 0.5 * h {
            return;
        }
        self.off_boundary_warned = true;
        let steps = (off / h).round().abs();
        let (side, fix) = match (off < 0.0, self.coupling) {
            (true, Coupling::Jacobi) => (
                "early",
                "under a Jacobi master cycle_counter.lead_steps = 1 (its default) and a counter cycle_time equal \
                 to the controller's",
            ),
            (true, _) => (
                "early",
                "under a plant-first (Gauss-Seidel) master that steps the counter first, set \
                 cycle_counter.lead_steps = 0",
            ),
            (false, Coupling::Jacobi) => (
                "late",
                "under a Jacobi master set cycle_counter.lead_steps = 1 (its default)",
            ),
            (false, _) => (
                "late",
                "under a plant-first master that steps the counter first, lead_steps = 0; stepped after the plant \
                 and the controller, lead_steps = 1",
            ),
        };
        log.warning(&format!(
            "the input 'cycle' changed in the step ending at t = {} s, {} s after the cycle started; the reference \
             lasts cycle_time = {} s, so the cycle ended {} step(s) {side} ({fix})",
            Num(t_end),
            Num(elapsed),
            Num(tf),
            Num(steps)
        ));
    }

    /// The loop is diverging when the armature closes in on the magnet (v < 0) with an air gap
    /// b + x less than half of the smallest the cycle asks for (b, where the reference starts,
    /// or the reset state's gap if smaller): said once, with what the controller knows of the
    /// likely cause, usually before the plant reports a closed gap (a loop that swings out and
    /// back within one step is not caught). A gap against the reference's would misfire: with
    /// the paper's slow gains the armature lags the reference by 0.3 mm.
    pub(crate) fn check_diverging(
        &mut self,
        values: &Values,
        t_end: f64,
        h: f64,
        log: &dyn EventLog,
    ) {
        let b = self.settings.model.plant.coil_b;
        let (x, v) = (values.r(vr::X), values.r(vr::V));
        let smallest = b.min(b + self.held.reset_state().x);
        if self.diverging_warned || !(b + x < 0.5 * smallest && v < 0.0) {
            return;
        }
        self.diverging_warned = true;
        let configured = self.settings.coupling;
        let mut causes = vec![format!(
            "the coupling: {} ({}){}",
            configured.code(),
            self.coupling.name(),
            if configured == Coupling::Auto {
                ", as the inputs showed"
            } else {
                ", set explicitly"
            }
        )];
        if self.coupling == Coupling::Derivatives {
            causes.push(
                "coupling 1 needs a master that passes u's output derivatives to the plant's input \
                 derivatives (fmi2SetRealInputDerivatives); a master that holds u needs coupling 4"
                    .to_string(),
            );
        } else {
            let limit = held::largest_step(&self.settings.model);
            causes.push(format!(
                "the step h = {} s (a held voltage needs at most {} s)",
                Num(h),
                Num(limit)
            ));
        }
        causes.push("gains or uncertainty bounds outside what the safeguard admits".to_string());
        log.warning(&format!(
            "the inputs of the doStep ending at t = {} s show an air gap b + x = {} m, closing, less than half of \
             the {} m the cycle starts from: the loop is diverging toward the magnet. Check {}",
            Num(t_end),
            Num(b + x),
            Num(smallest),
            causes.join("; ")
        ));
    }
}
