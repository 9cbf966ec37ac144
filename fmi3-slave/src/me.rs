//! FMI 3.0 Model Exchange (FMI 3.0.2 §3) on the same [`Instance`]: the continuous states,
//! their derivatives, the event indicators, Event Mode and Continuous-Time Mode. The state
//! machine is the Model Exchange mask of [`crate::state`]; the equations are the model's
//! `me_*` methods of [`fmi2_slave::Model`], the same that FMI 2.0 Model Exchange calls
//! (`fmi2_slave::me`), so no equation exists twice. Every refusal names the FMU (through the
//! log), the call and, where there is one, the variable. Citations are `file.adoc:line` of the
//! standard at tag v3.0.2 (`3_2` is `3_2_model_exchange_api.adoc`, `2_3`
//! `2_3_common_states.adoc`).
//!
//! What differs from FMI 2.0 Model Exchange: fmi3UpdateDiscreteStates is fmi2NewDiscreteStates
//! (the same [`Model::me_event`]); the input clocks set in Event Mode are applied there too,
//! first ([`Model::clock_event`], the discrete update the Co-Simulation Event Mode applies) and
//! then deactivated (`2_3:575`); fmi3SetTime is allowed in Continuous-Time Mode only (FMI 3.0
//! has no footnote 8 of FMI 2.0: an FMU without states also passes through Continuous-Time Mode
//! to the next time event); each event indicator is a variable ([`crate::instance::event_indicator_vr`]).

use fmi2_slave::model::{EventInfo, Model, StepError};
use fmi2_slave::{Num, Vr};

use crate::instance::{
    event_indicator_count, event_indicator_name, DiscreteStates, Instance, LogSink,
};
use crate::state::{Call, CallResult, Interface, Refused, State};

/// Tolerance for "not before the last committed time" (relative to time), as in FMI 2.0's
/// Model Exchange.
const TIME_TOLERANCE: f64 = 1e-12;

impl<M: Model, L: LogSink> Instance<M, L> {
    /// The values of the current time, states and inputs ([`Model::me_values`]); fmi3Discard
    /// with the model's reason outside its domain.
    pub(crate) fn me_refresh(&mut self, call: &str) -> CallResult {
        match self.model.me_values(&mut self.values, self.time) {
            Ok(()) => {
                self.me_stale = false;
                match fmi2_slave::instance::outputs_in_range(
                    self.bounded_outputs.iter().copied(),
                    &self.values,
                ) {
                    Ok(()) => self.out_of_range_warned = false,
                    Err(e) if !self.out_of_range_warned => {
                        self.out_of_range_warned = true;
                        let t = self.time;
                        self.warn(&format!(
                            "{call} at t = {}: {e}; said once until it is back within its range",
                            Num(t)
                        ));
                    }
                    Err(_) => {}
                }
                Ok(())
            }
            Err(e) => {
                let t = self.time;
                Err(self.refuse(Refused::Discard, format!("{call} at t = {}: {e}", Num(t))))
            }
        }
    }

    /// Refuse an array argument of the wrong length: the number the FMU has and the call's.
    fn check_len(&mut self, call: &str, what: &str, given: usize, expected: usize) -> CallResult {
        match fmi2_slave::me::wrong_length(call, what, given, expected) {
            None => Ok(()),
            Some(why) => Err(self.error(why)),
        }
    }

    /// In Continuous-Time Mode fmi3SetFloat64 may set continuous states by their variables.
    pub(crate) fn set_states_by_variable(&mut self, vrs: &[Vr], vals: &[f64]) {
        fmi2_slave::me::set_states_by_variable(&mut self.model, self.states, vrs, vals);
    }

    /// Event indicator `k` as a variable (fmi3GetFloat64 of its value reference), after the
    /// get frame has refreshed the values.
    pub(crate) fn event_indicator(&mut self, call: &str, k: usize) -> CallResult<f64> {
        let mut z = vec![0.0; event_indicator_count::<M>()];
        let t = self.time;
        if let Err(e) = self.model.me_event_indicators(&self.values, t, &mut z) {
            return Err(self.refuse(Refused::Discard, format!("{call} at t = {}: {e}", Num(t))));
        }
        match z[k] {
            v if v.is_finite() => Ok(v),
            v => Err(self.refuse(
                Refused::Discard,
                format!(
                    "{call} at t = {}: '{}' = {v} is not finite",
                    Num(t),
                    event_indicator_name(k)
                ),
            )),
        }
    }

    /// fmi3EnterEventMode from Continuous-Time Mode (`3_2:180-196`), after the state check:
    /// the model keeps the inputs of the left limit ([`Model::me_enter_event_mode`]).
    pub(crate) fn me_enter_event_mode(&mut self) {
        self.model.me_enter_event_mode(&self.values, self.time);
        self.state = State::EventMode;
        self.me.committed_time = self.time;
        self.me.discrete_done = false;
    }

    /// fmi3UpdateDiscreteStates in Model Exchange, after the state check: the active input
    /// clocks' update ([`Model::clock_event`]), then the model's event ([`Model::me_event`]);
    /// the clocks are inactive afterwards (`2_3:575`).
    pub(crate) fn me_update_discrete_states(&mut self) -> CallResult<DiscreteStates> {
        const CALL: &str = "fmi3UpdateDiscreteStates";
        let t = self.time;
        // (No output clock is ever active in Model Exchange: only fmi3DoStep ticks them.)
        let active: Vec<Vr> = M::CLOCKS
            .iter()
            .zip(&self.clocks)
            .filter(|(_, &a)| a)
            .map(|(c, _)| c.vr)
            .collect();
        let result = {
            let events = crate::instance::Events {
                sink: &self.sink,
                events: self.category_enabled("logEvents"),
                warnings: self.category_enabled("logStatusWarning"),
                model: M::INFO.model_identifier,
                call: CALL,
            };
            let (model, values) = (&mut self.model, &mut self.values);
            let clock = if active.is_empty() {
                Ok(EventInfo::default())
            } else {
                model.clock_event(values, &active, t, &events)
            };
            clock.and_then(|c| {
                model.me_event(values, t, &events).map(|m| EventInfo {
                    new_discrete_states_needed: c.new_discrete_states_needed
                        || m.new_discrete_states_needed,
                    terminate_simulation: c.terminate_simulation || m.terminate_simulation,
                    nominals_of_continuous_states_changed: c.nominals_of_continuous_states_changed
                        || m.nominals_of_continuous_states_changed,
                    values_of_continuous_states_changed: c.values_of_continuous_states_changed
                        || m.values_of_continuous_states_changed,
                    next_event_time: match (c.next_event_time, m.next_event_time) {
                        (Some(a), Some(b)) => Some(a.min(b)),
                        (a, b) => a.or(b),
                    },
                })
            })
        };
        self.me_stale = true;
        self.clocks.fill(false);
        match result {
            Ok(info) => {
                if let Some(next) = info.next_event_time {
                    if !(next.is_finite() && next >= t) {
                        return Err(self.error(format!(
                            "{CALL} at t = {}: the model announced its next event at {}, not a finite time from now",
                            Num(t),
                            Num(next)
                        )));
                    }
                }
                self.me.event = info;
                self.me.discrete_done = !info.new_discrete_states_needed;
                Ok(DiscreteStates {
                    discrete_states_need_update: info.new_discrete_states_needed,
                    terminate_simulation: info.terminate_simulation,
                    nominals_of_continuous_states_changed: info
                        .nominals_of_continuous_states_changed,
                    values_of_continuous_states_changed: info.values_of_continuous_states_changed,
                    next_event_time: info.next_event_time,
                })
            }
            Err(StepError::Discard(m)) | Err(StepError::Error(m)) => {
                Err(self.error(format!("{CALL} at t = {}: {m}", Num(t))))
            }
        }
    }

    /// fmi3EnterContinuousTimeMode: after fmi3UpdateDiscreteStates returned
    /// discreteStatesNeedUpdate = false at this event and since the last set (`2_3:667-675`).
    pub fn enter_continuous_time_mode(&mut self) -> CallResult {
        const CALL: &str = "fmi3EnterContinuousTimeMode";
        self.check(Call::EnterContinuousTimeMode)?;
        if !self.me.discrete_done {
            return Err(self.error(format!(
                "{CALL} before fmi3UpdateDiscreteStates returned discreteStatesNeedUpdate = fmi3False at this event \
                 (after the last set or fmi3SetClock; the event iteration must be complete, 2_3_common_states.adoc:623-675)"
            )));
        }
        if self.me.event.terminate_simulation {
            return Err(self.error(format!(
                "{CALL}: the last fmi3UpdateDiscreteStates returned terminateSimulation = fmi3True; call fmi3Terminate"
            )));
        }
        self.state = State::ContinuousTimeMode;
        Ok(())
    }

    /// fmi3CompletedIntegratorStep: (enterEventMode, terminateSimulation). The integrator may
    /// not go back before this time any more.
    pub fn completed_integrator_step(&mut self) -> CallResult<(bool, bool)> {
        self.check(Call::CompletedIntegratorStep)?;
        self.me.committed_time = self.time;
        Ok((false, false))
    }

    /// fmi3SetTime (`3_2:57-76`): finite, and not before the last fmi3CompletedIntegratorStep or
    /// event.
    pub fn set_time(&mut self, t: f64) -> CallResult {
        const CALL: &str = "fmi3SetTime";
        self.check(Call::SetTime)?;
        if !t.is_finite() {
            return Err(self.error(format!("{CALL}: time {t} is not finite")));
        }
        let committed = self.me.committed_time;
        if t < committed - TIME_TOLERANCE * committed.abs().max(1.0) {
            return Err(self.error(format!(
                "{CALL}: time {} is before {}, the time of the last fmi3CompletedIntegratorStep or event (the \
                 integrator may not go back over it; use fmi3SetFMUState)",
                Num(t),
                Num(committed)
            )));
        }
        self.time = t;
        self.me_stale = true;
        Ok(())
    }

    /// fmi3SetContinuousStates (`3_2:84-101`): nx finite values.
    pub fn set_continuous_states(&mut self, x: &[f64]) -> CallResult {
        const CALL: &str = "fmi3SetContinuousStates";
        self.check(Call::SetContinuousStates)?;
        self.check_len(CALL, "nContinuousStates", x.len(), self.states.len())?;
        if let Some(why) =
            fmi2_slave::me::non_finite_state::<M>(CALL, "continuousStates", self.states, x)
        {
            return Err(self.error(why));
        }
        self.model.me_set_states(x);
        self.me_stale = true;
        Ok(())
    }

    pub fn get_continuous_states(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi3GetContinuousStates";
        self.check(Call::GetContinuousStates)?;
        self.check_len(CALL, "nContinuousStates", out.len(), self.states.len())?;
        if self.state == State::InitializationMode {
            self.refresh(CALL)?;
        }
        self.model.me_states(out);
        Ok(())
    }

    pub fn get_nominals_of_continuous_states(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi3GetNominalsOfContinuousStates";
        self.check(Call::GetNominalsOfContinuousStates)?;
        self.check_len(CALL, "nContinuousStates", out.len(), self.states.len())?;
        self.model.me_nominals(out);
        if let Some(k) = out.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            let name = M::INFO.variables[self.states[k].0 as usize].name;
            let v = out[k];
            out.fill(1.0);
            return Err(self.error(format!(
                "{CALL}: the nominal of '{name}' is {v}, not positive (a fault of this FMU)"
            )));
        }
        Ok(())
    }

    pub fn get_continuous_state_derivatives(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi3GetContinuousStateDerivatives";
        self.check(Call::GetContinuousStateDerivatives)?;
        self.check_len(CALL, "nContinuousStates", out.len(), self.states.len())?;
        if self.state == State::InitializationMode {
            self.refresh(CALL)?;
        }
        let (t, states) = (self.time, self.states);
        fmi2_slave::me::checked_values(
            CALL,
            t,
            out,
            |o| self.model.me_derivatives(&self.values, t, o),
            |k| format!("'{}'", M::INFO.variables[states[k].1 as usize].name),
        )
        .map_err(|why| self.refuse(Refused::Discard, why))
    }

    pub fn get_event_indicators(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi3GetEventIndicators";
        self.check(Call::GetEventIndicators)?;
        self.check_len(
            CALL,
            "nEventIndicators",
            out.len(),
            event_indicator_count::<M>(),
        )?;
        if self.state == State::InitializationMode {
            self.refresh(CALL)?;
        }
        let t = self.time;
        fmi2_slave::me::checked_values(
            CALL,
            t,
            out,
            |o| self.model.me_event_indicators(&self.values, t, o),
            |k| format!("'{}'", event_indicator_name(k)),
        )
        .map_err(|why| self.refuse(Refused::Discard, why))
    }

    /// fmi3GetNumberOfContinuousStates (`2_3:245-262`).
    pub fn number_of_continuous_states(&mut self) -> CallResult<usize> {
        self.check(Call::GetNumberOfContinuousStates)?;
        Ok(self.states.len())
    }

    /// fmi3GetNumberOfEventIndicators (`2_3:264-281`).
    pub fn number_of_event_indicators(&mut self) -> CallResult<usize> {
        self.check(Call::GetNumberOfEventIndicators)?;
        Ok(event_indicator_count::<M>())
    }

    /// Whether this is a Model Exchange instance.
    pub fn is_model_exchange(&self) -> bool {
        self.interface == Interface::ModelExchange
    }
}
