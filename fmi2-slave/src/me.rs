//! FMI 2.0 Model Exchange (FMI 2.0.5 chapter 3) on the same [`Instance`]: the state vector, its
//! derivatives, the event indicators, Event and Continuous-Time Mode. The state machine is the
//! Model Exchange column of [`crate::state`]; the model supplies its equations through the
//! `me_*` methods of [`Model`]. Every refusal names the FMU (through the log), the call and,
//! where there is one, the variable.

use serde::{Deserialize, Serialize};

use crate::instance::{Events, Instance, LogSink};
use crate::model::{EventInfo, Model, StepError};
use crate::state::{Call, CallResult, Refused, State};
use crate::variables::Vr;
use crate::Num;

/// Tolerance for "not before the last committed time" (relative to time).
const TIME_TOLERANCE: f64 = 1e-12;

/// The Model Exchange bookkeeping of an FMU state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeSnapshot {
    /// The time of the last fmi2CompletedIntegratorStep, fmi2EnterEventMode or initialization:
    /// fmi2SetTime may not go back before it (FMI 2.0.5 §3.2.2).
    pub committed_time: f64,
    /// fmi2NewDiscreteStates returned newDiscreteStatesNeeded = false at this event instant:
    /// fmi2EnterContinuousTimeMode (and, for an FMU without states, fmi2SetTime) may follow.
    pub discrete_done: bool,
    /// The last fmi2NewDiscreteStates's answer.
    pub event: EventInfo,
}

/// The continuous states of a model: the variables its derivatives name, in table order, and
/// the derivatives (computed once per model type).
pub fn states_of<M: Model>() -> &'static [(Vr, Vr)] {
    crate::instance::states_of::<M>()
}

/// The number of continuous states.
pub fn nx<M: Model>() -> usize {
    states_of::<M>().len()
}

/// The number of event indicators.
pub fn ni<M: Model>() -> usize {
    M::MODEL_EXCHANGE.map_or(0, |me| me.event_indicators)
}

/// The checks of a Model Exchange state from outside.
pub(crate) fn check_me_snapshot<M: Model>(snap: &crate::Snapshot<M>) -> Result<(), String> {
    let me = &snap.me;
    if !me.committed_time.is_finite()
        || me.committed_time > snap.time + 1e-9 * snap.time.abs().max(1.0)
    {
        return Err(format!(
            "its committed time {} is not a finite time at or before its time {}",
            Num(me.committed_time),
            Num(snap.time)
        ));
    }
    if me.committed_time < snap.start_time - 1e-9 * snap.start_time.abs().max(1.0) {
        return Err(format!(
            "its committed time {} is before its start time {}",
            Num(me.committed_time),
            Num(snap.start_time)
        ));
    }
    if let Some(t) = me.event.next_event_time {
        if !t.is_finite() {
            return Err(format!("its next event time {t} is not finite"));
        }
    }
    if snap.state == State::ContinuousTimeMode && !me.discrete_done {
        return Err("Continuous-Time Mode without a completed event iteration".into());
    }
    let mut x = vec![0.0; nx::<M>()];
    snap.model.me_states(&mut x);
    if let Some(k) = x.iter().position(|v| !v.is_finite()) {
        return Err(format!("its continuous state {k} is {}", x[k]));
    }
    Ok(())
}

impl<M: Model, L: LogSink> Instance<M, L> {
    /// The values of the current time, states and inputs ([`Model::me_values`]).
    pub(crate) fn me_refresh(&mut self, call: &str) -> CallResult {
        let s = &mut self.snapshot;
        match s.model.me_values(&mut s.values, s.time) {
            Ok(()) => {
                self.me_stale = false;
                // An output beyond its declared range is warned about once until it is back
                // within, as after a doStep.
                match crate::instance::outputs_in_range(
                    self.bounded_outputs.iter().copied(),
                    &self.snapshot.values,
                ) {
                    Ok(()) => self.out_of_range_warned = false,
                    Err(e) if !self.out_of_range_warned => {
                        self.out_of_range_warned = true;
                        let t = self.snapshot.time;
                        self.warn(format!(
                            "{call} at t = {}: {e}; said once until it is back within its range",
                            Num(t)
                        ));
                    }
                    Err(_) => {}
                }
                Ok(())
            }
            Err(e) => {
                let t = self.snapshot.time;
                Err(self.refuse(Refused::Discard, format!("{call} at t = {}: {e}", Num(t))))
            }
        }
    }

    /// Refuse an array argument of the wrong length: the number the FMU has and the call's.
    fn check_len(&mut self, call: &str, what: &str, given: usize, expected: usize) -> CallResult {
        match wrong_length(call, what, given, expected) {
            None => Ok(()),
            Some(why) => Err(self.error(why)),
        }
    }

    /// In Continuous-Time Mode fmi2SetReal may set continuous states by their variables.
    pub(crate) fn set_states_by_variable(&mut self, vrs: &[Vr], vals: &[f64]) {
        set_states_by_variable(&mut self.snapshot.model, self.states, vrs, vals);
    }

    pub fn enter_event_mode(&mut self) -> CallResult {
        self.check(Call::EnterEventMode)?;
        let s = &mut self.snapshot;
        s.model.me_enter_event_mode(&s.values, s.time);
        s.state = State::EventMode;
        s.me.committed_time = s.time;
        s.me.discrete_done = false;
        Ok(())
    }

    pub fn new_discrete_states(&mut self) -> CallResult<EventInfo> {
        const CALL: &str = "fmi2NewDiscreteStates";
        self.check(Call::NewDiscreteStates)?;
        let events = Events {
            sink: &self.sink,
            enabled: self.log_events,
            model: M::INFO.model_identifier,
        };
        let s = &mut self.snapshot;
        let t = s.time;
        let result = s.model.me_event(&mut s.values, t, &events);
        self.me_stale = true;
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
                let s = &mut self.snapshot;
                s.me.event = info;
                s.me.discrete_done = !info.new_discrete_states_needed;
                Ok(info)
            }
            Err(StepError::Discard(m)) | Err(StepError::Error(m)) => {
                Err(self.error(format!("{CALL} at t = {}: {m}", Num(t))))
            }
        }
    }

    pub fn enter_continuous_time_mode(&mut self) -> CallResult {
        const CALL: &str = "fmi2EnterContinuousTimeMode";
        self.check(Call::EnterContinuousTimeMode)?;
        if !self.snapshot.me.discrete_done {
            return Err(self.error(format!(
                "{CALL} before fmi2NewDiscreteStates returned newDiscreteStatesNeeded = fmi2False at this event \
                 (FMI 2.0.5 §3.2.3: the event iteration must be complete)"
            )));
        }
        if self.snapshot.me.event.terminate_simulation {
            return Err(self.error(format!(
                "{CALL}: the last fmi2NewDiscreteStates returned terminateSimulation = fmi2True; call fmi2Terminate"
            )));
        }
        self.snapshot.state = State::ContinuousTimeMode;
        Ok(())
    }

    /// fmi2CompletedIntegratorStep: (enterEventMode, terminateSimulation). The integrator
    /// may not go back before this time any more.
    pub fn completed_integrator_step(&mut self) -> CallResult<(bool, bool)> {
        self.check(Call::CompletedIntegratorStep)?;
        self.snapshot.me.committed_time = self.snapshot.time;
        Ok((false, false))
    }

    pub fn set_time(&mut self, t: f64) -> CallResult {
        const CALL: &str = "fmi2SetTime";
        self.check(Call::SetTime)?;
        let s = &self.snapshot;
        if !t.is_finite() {
            return Err(self.error(format!("{CALL}: time {t} is not finite")));
        }
        let committed = s.me.committed_time;
        if t < committed - TIME_TOLERANCE * committed.abs().max(1.0) {
            return Err(self.error(format!(
                "{CALL}: time {} is before {}, the time of the last fmi2CompletedIntegratorStep or event (FMI 2.0.5 \
                 §3.2.2 does not allow going back over it; use fmi2SetFMUstate)",
                Num(t),
                Num(committed)
            )));
        }
        if s.state == State::EventMode {
            // Footnote 8 of the table: only a pure discrete-time FMU, after the event iteration.
            if !self.states.is_empty() {
                return Err(self.error(format!(
                    "{CALL} in Event Mode: allowed only for an FMU without continuous states (this one has {}; \
                     FMI 2.0.5 §3.2.3, footnote 8)",
                    self.states.len()
                )));
            }
            if !s.me.discrete_done {
                return Err(self.error(format!(
                    "{CALL} in Event Mode before fmi2NewDiscreteStates returned newDiscreteStatesNeeded = fmi2False \
                     (FMI 2.0.5 §3.2.3, footnote 8)"
                )));
            }
            // The next event instant.
            let s = &mut self.snapshot;
            s.me.committed_time = t;
            s.me.discrete_done = false;
        }
        self.snapshot.time = t;
        self.me_stale = true;
        Ok(())
    }

    pub fn set_continuous_states(&mut self, x: &[f64]) -> CallResult {
        const CALL: &str = "fmi2SetContinuousStates";
        self.check(Call::SetContinuousStates)?;
        self.check_len(CALL, "nx", x.len(), self.states.len())?;
        if let Some(why) = non_finite_state::<M>(CALL, "x", self.states, x) {
            return Err(self.error(why));
        }
        self.snapshot.model.me_set_states(x);
        self.me_stale = true;
        Ok(())
    }

    pub fn get_continuous_states(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi2GetContinuousStates";
        self.check(Call::GetContinuousStates)?;
        self.check_len(CALL, "nx", out.len(), self.states.len())?;
        if self.snapshot.state == State::InitializationMode {
            self.refresh(CALL)?;
        }
        self.snapshot.model.me_states(out);
        Ok(())
    }

    pub fn get_nominals_of_continuous_states(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi2GetNominalsOfContinuousStates";
        self.check(Call::GetNominalsOfContinuousStates)?;
        self.check_len(CALL, "nx", out.len(), self.states.len())?;
        self.snapshot.model.me_nominals(out);
        if let Some(k) = out.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            let name = M::INFO.variables[self.states[k].0 as usize].name;
            return Err(self.error(format!(
                "{CALL}: the nominal of '{name}' is {}, not positive (a fault of this FMU)",
                out[k]
            )));
        }
        Ok(())
    }

    pub fn get_derivatives(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi2GetDerivatives";
        self.check(Call::GetDerivatives)?;
        self.check_len(CALL, "nx", out.len(), self.states.len())?;
        if self.snapshot.state == State::InitializationMode {
            self.refresh(CALL)?;
        }
        let (s, states) = (&self.snapshot, self.states);
        let t = s.time;
        checked_values(
            CALL,
            t,
            out,
            |o| s.model.me_derivatives(&s.values, t, o),
            |k| format!("'{}'", M::INFO.variables[states[k].1 as usize].name),
        )
        .map_err(|why| self.refuse(Refused::Discard, why))
    }

    pub fn get_event_indicators(&mut self, out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi2GetEventIndicators";
        self.check(Call::GetEventIndicators)?;
        self.check_len(CALL, "ni", out.len(), ni::<M>())?;
        if self.snapshot.state == State::InitializationMode {
            self.refresh(CALL)?;
        }
        let s = &self.snapshot;
        let t = s.time;
        checked_values(
            CALL,
            t,
            out,
            |o| s.model.me_event_indicators(&s.values, t, o),
            |k| format!("event indicator {k}"),
        )
        .map_err(|why| self.refuse(Refused::Discard, why))
    }
}

/// What the model computes into `out` (its derivatives or event indicators) at `t`, checked
/// for both FMI layers: Err with the reason for fmi2Discard / fmi3Discard when the model refuses
/// or a value is not finite (`name(k)` names value k), and then `out` is all 0: nothing that is
/// not finite is passed on.
pub fn checked_values(
    call: &str,
    t: f64,
    out: &mut [f64],
    compute: impl FnOnce(&mut [f64]) -> Result<(), String>,
    name: impl Fn(usize) -> String,
) -> Result<(), String> {
    let why = match compute(out) {
        Err(e) => format!("{call} at t = {}: {e}", Num(t)),
        Ok(()) => match out.iter().position(|v| !v.is_finite()) {
            None => return Ok(()),
            Some(k) => format!(
                "{call} at t = {}: {} = {} is not finite",
                Num(t),
                name(k),
                out[k]
            ),
        },
    };
    out.fill(0.0);
    Err(why)
}

/// The first continuous state in `x` that is not finite, as the message both layers give:
/// "{array}[k] ('name') = value is not finite" (`states`: the model's, [`states_of`]).
pub fn non_finite_state<M: Model>(
    call: &str,
    array: &str,
    states: &[(Vr, Vr)],
    x: &[f64],
) -> Option<String> {
    let k = x.iter().position(|v| !v.is_finite())?;
    let name = M::INFO.variables[states[k].0 as usize].name;
    Some(format!(
        "{call}: {array}[{k}] ('{name}') = {} is not finite",
        x[k]
    ))
}

/// Why an array argument of `given` items is refused where the FMU has `expected` (None: the
/// lengths agree). Both FMI layers' Model Exchange calls.
pub fn wrong_length(call: &str, what: &str, given: usize, expected: usize) -> Option<String> {
    (given != expected).then(|| {
        format!("{call}: {what} = {given}, but this FMU has {expected} (modelDescription.xml)")
    })
}

/// Set the continuous states among `vrs` to `vals` in the model (`states`: its (state,
/// derivative) value references, [`crate::instance::states_of`]); nothing if `vrs` names none.
/// In Continuous-Time Mode fmi2SetReal and fmi3SetFloat64 may set states by their variables.
pub fn set_states_by_variable<M: Model>(
    model: &mut M,
    states: &[(Vr, Vr)],
    vrs: &[Vr],
    vals: &[f64],
) {
    if states.is_empty() || !vrs.iter().any(|vr| states.iter().any(|(s, _)| s == vr)) {
        return;
    }
    let mut x = vec![0.0; states.len()];
    model.me_states(&mut x);
    for (&vr, &v) in vrs.iter().zip(vals) {
        if let Some(k) = states.iter().position(|(s, _)| *s == vr) {
            x[k] = v;
        }
    }
    model.me_set_states(&x);
}
