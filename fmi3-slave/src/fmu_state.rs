//! FMU states of FMI 3.0 (fmi3GetFMUState, fmi3SetFMUState, fmi3SerializeFMUState,
//! fmi3DeserializeFMUState): what a state holds, its serialized form (plain JSON with its own
//! format tag and version, beside the FMI 2.0 layer's), and the checks of a state from outside.
//!
//! A state of this layer holds the FMI 3.0 state (Instantiated, Initialization Mode, Event
//! Mode, Step Mode, Terminated), the clock activations, `eventModeUsed`, and in Event Mode the
//! model at the start of the super-dense time instant (every evaluation of the event starts
//! from it). A serialized state comes from outside: before it becomes an instance's, the FMI
//! 2.0 layer's checks of values and model ([`fmi2_slave::fmu_state::check_snapshot`]) run on
//! it, then this layer's: the fields of FMI 3.0 against the state, and in Event Mode the
//! event evaluated again from the instant's model, which must give the state's model and
//! values bit for bit. A refused state is fmi3Error with the field named, and the instance
//! enters Terminated (`2_3_common_states.adoc:24`); the importer can then set a state it saved
//! before or call fmi3Reset (`2_2_common_mechanisms.adoc:224`). Citations are `file.adoc:line`
//! of the standard at tag v3.0.2.

use serde::{Deserialize, Serialize};

use fmi2_slave::fmu_state::{self as fmi2_state, longest_bytes, no_unknown_fields, short};
use fmi2_slave::me::MeSnapshot;
use fmi2_slave::model::{EventInfo, InputPolynomial, Model, Values};
use fmi2_slave::{Causality, Num, Vr};

use crate::instance::{instantiation_token, Instance, LogSink};
use crate::state::{Call, CallResult, Interface, State};

/// Everything an FMI 3.0 FMU state captures.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Snapshot<M> {
    pub state: State,
    /// `eventModeUsed` of the instance that saved it: a state is restored only into an instance
    /// instantiated with the same (Event Mode exists only with it, `2_3_common_states.adoc:90`).
    pub event_mode_used: bool,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    /// Step Mode: a variable was set since the last fmi3DoStep (a get is then refused,
    /// `4_2_co-simulation_api.adoc:66`).
    pub set_since_step: bool,
    pub values: Values,
    pub inputs: Vec<InputPolynomial>,
    pub model: M,
    /// The activation of each clock of [`Model::CLOCKS`], in list order (Event Mode; in Step
    /// Mode the output clocks a step ticked, until Event Mode handles them).
    pub clocks: Vec<bool>,
    /// Co-Simulation: the output clocks the last fmi3DoStep ticked were handled by
    /// fmi3UpdateDiscreteStates (so a tick the model holds with its clock inactive is not one
    /// the importer still has to handle).
    pub ticks_handled: bool,
    /// Event Mode: the model at the start of the super-dense time instant.
    pub event_base: Option<M>,
    /// Event Mode: fmi3UpdateDiscreteStates is still needed before fmi3EnterStepMode.
    pub update_needed: bool,
    /// Event Mode: what the last evaluation of the event reported (for
    /// fmi3UpdateDiscreteStates).
    pub event_info: EventInfo,
    /// The warning about an output beyond its declared range was given.
    pub out_of_range_warned: bool,
    /// Model Exchange: the time line and the event iteration (`Some` exactly for a state saved
    /// by a Model Exchange instance; absent from a Co-Simulation state's bytes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub me: Option<MeSnapshot>,
}

/// The envelope of a serialized state.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SerializedState<M> {
    format: String,
    version: u32,
    model_identifier: String,
    instantiation_token: String,
    snapshot: Snapshot<M>,
}

/// The format tag of this layer's serialized states (the FMI 2.0 layer's is
/// [`fmi2_slave::fmu_state::STATE_FORMAT`]: a state of one layer is refused by the other).
pub const STATE_FORMAT: &str = "fmi3-slave FMU state";
/// Raised whenever the serialized form changes (version 2: learner 3's running θ is that of
/// the gains the safeguard ran, not its proposal).
pub const STATE_VERSION: u32 = 2;

/// The most bytes fmi3DeserializeFMUState parses: [`fmi2_slave::fmu_state::STATE_SIZE_FACTOR`]
/// times an honest state's bound. That bound is the serialized start state with the instant's
/// model present and every number at its longest, plus twice the room the model declares for
/// what grows in a run ([`Model::STATE_GROWTH_BYTES`]; the state holds two models in Event Mode).
pub fn max_state_bytes<M: Model>() -> usize {
    let mut start = fresh_snapshot::<M>();
    start.event_base = Some(start.model.clone());
    start.me = Some(MeSnapshot {
        event: EventInfo {
            next_event_time: Some(0.0),
            ..Default::default()
        },
        ..Default::default()
    });
    let env = SerializedState {
        format: STATE_FORMAT.to_string(),
        version: STATE_VERSION,
        model_identifier: M::INFO.model_identifier.to_string(),
        instantiation_token: instantiation_token::<M>().to_string(),
        snapshot: start,
    };
    let honest =
        serde_json::to_value(&env).map_or(0, |v| longest_bytes(&v)) + 2 * M::STATE_GROWTH_BYTES;
    fmi2_state::STATE_SIZE_FACTOR * honest
}

/// The state of a fresh instance (for the size bound).
fn fresh_snapshot<M: Model>() -> Snapshot<M> {
    let values = Values::from_start(M::INFO.variables);
    let inputs = M::INFO
        .variables
        .iter()
        .map(|v| InputPolynomial {
            value: values.real[v.vr as usize],
            ..Default::default()
        })
        .collect();
    let model = M::new(&values);
    Snapshot {
        state: State::Instantiated,
        event_mode_used: true,
        time: 0.0,
        start_time: 0.0,
        stop_time: None,
        set_since_step: false,
        values,
        inputs,
        model,
        clocks: vec![false; M::CLOCKS.len()],
        ticks_handled: false,
        event_base: None,
        update_needed: false,
        event_info: EventInfo::default(),
        out_of_range_warned: false,
        me: None,
    }
}

impl<M: Model, L: LogSink> Instance<M, L> {
    /// fmi3GetFMUState: the instance's state. In Event Mode a pending event (an input or a
    /// clock set since the last evaluation) is evaluated first, as a get would, so that the
    /// state's values and model agree; that evaluation's refusal is the call's. In Terminated
    /// the bookkeeping of the mode left (the instant's model, clocks, a set in Step Mode) is
    /// not saved: no call of Terminated reads it.
    pub fn snapshot(&mut self) -> CallResult<Snapshot<M>> {
        const CALL: &str = "fmi3GetFMUState";
        self.check_named(Call::FmuState, CALL)?;
        let me = self.interface == Interface::ModelExchange;
        if me
            && self.me_stale
            && matches!(
                self.state,
                State::EventMode | State::ContinuousTimeMode | State::Terminated
            )
        {
            // The values of the current time, states and inputs, so that the state is
            // consistent (a state outside the model's domain is saved as it is), as FMI 2.0's
            // Model Exchange saves it.
            if self.model.me_values(&mut self.values, self.time).is_ok() {
                self.me_stale = false;
            }
        }
        if self.state == State::EventMode && !me {
            self.evaluate_event(CALL)?;
        }
        let terminated = self.state == State::Terminated;
        let event = self.state == State::EventMode;
        Ok(Snapshot {
            state: self.state,
            event_mode_used: self.event_mode_used,
            time: self.time,
            start_time: self.start_time,
            stop_time: self.stop_time,
            set_since_step: self.set_since_step && !terminated,
            values: self.values.clone(),
            inputs: self.inputs.clone(),
            model: self.model.clone(),
            // Step Mode: the output clocks of a step whose event is still to be handled.
            clocks: if event || self.state == State::StepMode {
                self.clocks.clone()
            } else {
                vec![false; M::CLOCKS.len()]
            },
            ticks_handled: self.ticks_handled
                && matches!(self.state, State::EventMode | State::StepMode),
            event_base: if event { self.event_base.clone() } else { None },
            update_needed: self.update_needed && event,
            event_info: if event {
                self.event_info
            } else {
                EventInfo::default()
            },
            out_of_range_warned: self.out_of_range_warned,
            me: me.then_some(self.me),
        })
    }

    /// fmi3SetFMUState: the instance becomes the state (a state this layer made: from
    /// fmi3GetFMUState, or from fmi3DeserializeFMUState, which checked it). Refused if it was
    /// saved with another `eventModeUsed`.
    pub fn restore(&mut self, snap: &Snapshot<M>) -> CallResult {
        const CALL: &str = "fmi3SetFMUState";
        self.check_named(Call::FmuState, CALL)?;
        if snap.values.real.len() != M::INFO.variables.len() || snap.clocks.len() != M::CLOCKS.len()
        {
            return Err(self.error(format!(
                "{CALL}: the FMU state does not belong to this model"
            )));
        }
        if snap.me.is_some() != (self.interface == Interface::ModelExchange) {
            let saved = match snap.me {
                Some(_) => Interface::ModelExchange,
                None => Interface::CoSimulation,
            };
            return Err(self.error(format!(
                "{CALL}: the FMU state was saved by a {} instance, this one is {}",
                saved.name(),
                self.interface.name()
            )));
        }
        if snap.event_mode_used != self.event_mode_used {
            return Err(self.error(format!(
                "{CALL}: the FMU state's event_mode_used = {} is not this instance's eventModeUsed = {}",
                snap.event_mode_used, self.event_mode_used
            )));
        }
        let s = snap.clone();
        self.state = s.state;
        self.time = s.time;
        self.start_time = s.start_time;
        self.stop_time = s.stop_time;
        self.set_since_step = s.set_since_step;
        self.values = s.values;
        self.inputs = s.inputs;
        self.model = s.model;
        self.clocks = s.clocks;
        self.ticks_handled = s.ticks_handled;
        self.event_base = s.event_base;
        self.update_needed = s.update_needed;
        self.event_info = s.event_info;
        self.out_of_range_warned = s.out_of_range_warned;
        self.me = s.me.unwrap_or_default();
        self.me_stale = true;
        self.event_pending = false;
        // Instantiated and Initialization Mode: the initial values are computed again from the
        // values at the next get, as after any set.
        self.dirty = true;
        Ok(())
    }

    /// fmi3SerializedFMUStateSize and fmi3SerializeFMUState: the state as bytes.
    pub fn serialize_snapshot(&mut self, call: &str, snap: &Snapshot<M>) -> CallResult<Vec<u8>> {
        self.check_named(Call::FmuState, call)?;
        let env = SerializedState {
            format: STATE_FORMAT.to_string(),
            version: STATE_VERSION,
            model_identifier: M::INFO.model_identifier.to_string(),
            instantiation_token: instantiation_token::<M>().to_string(),
            snapshot: snap.clone(),
        };
        serde_json::to_vec(&env).map_err(|e| self.error(format!("{call}: {e}")))
    }

    /// fmi3DeserializeFMUState: a state from outside, checked before it is returned. A refused
    /// state is fmi3Error (Terminated) with the reason naming the field; the instance's own
    /// content is untouched.
    pub fn deserialize_snapshot(&mut self, bytes: &[u8]) -> CallResult<Snapshot<M>> {
        const CALL: &str = "fmi3DeserializeFMUState";
        self.check_named(Call::FmuState, CALL)?;
        let limit = max_state_bytes::<M>();
        if bytes.len() > limit {
            return Err(self.error(format!(
                "{CALL}: {} bytes, more than the {limit} bytes a serialized state of this FMU may have \
                 ({} times the largest honest state's bound)",
                bytes.len(),
                fmi2_state::STATE_SIZE_FACTOR
            )));
        }
        let raw: serde_json::Value = serde_json::from_slice(bytes)
            .map_err(|e| self.error(format!("{CALL}: not a serialized state of this FMU: {e}")))?;
        // The tag first, so that a state of the FMI 2.0 layer or of another version is named as
        // such rather than by its first unknown field.
        let tag = |k: &str| raw.get(k).cloned().unwrap_or(serde_json::Value::Null);
        let (format, version) = (tag("format"), tag("version"));
        if format.as_str() != Some(STATE_FORMAT) || version.as_u64() != Some(STATE_VERSION as u64) {
            return Err(self.error(format!(
                "{CALL}: format {} version {} is not '{STATE_FORMAT}' version {STATE_VERSION}",
                short(&format.to_string()),
                short(&version.to_string())
            )));
        }
        let env: SerializedState<M> = serde_json::from_value(raw.clone())
            .map_err(|e| self.error(format!("{CALL}: not a serialized state of this FMU: {e}")))?;
        let token = instantiation_token::<M>();
        if env.model_identifier != M::INFO.model_identifier || env.instantiation_token != token {
            return Err(self.error(format!(
                "{CALL}: the state was saved by '{}' {}, not by this FMU ({} {token}): its \
                 model_identifier/instantiation_token name another FMU or another build",
                short(&env.model_identifier),
                short(&env.instantiation_token),
                M::INFO.model_identifier
            )));
        }
        // Every field of the document must be one of the state's (the models' own fields
        // included: nothing is accepted and ignored).
        let typed = serde_json::to_value(&env).map_err(|e| self.error(format!("{CALL}: {e}")))?;
        if let Err(path) = no_unknown_fields(&raw, &typed, String::new()) {
            return Err(self.error(format!(
                "{CALL}: the state is refused: '{}' is not a field of this FMU's state",
                short(&path)
            )));
        }
        if let Err(why) = check_snapshot(&env.snapshot) {
            return Err(self.error(format!("{CALL}: the state is refused: {why}")));
        }
        Ok(env.snapshot)
    }
}

/// The FMI 2.0 state that stands for an FMI 3.0 state in the FMI 2.0 layer's checks: Event
/// Mode and Step Mode are past initialization, like Step Complete.
fn as_fmi2<M: Model>(snap: &Snapshot<M>) -> Result<fmi2_state::Snapshot<M>, String> {
    use fmi2_slave::State as S2;
    let me = snap.me.is_some();
    let state = match (snap.state, me) {
        (State::Instantiated, _) => S2::Instantiated,
        (State::InitializationMode, _) => S2::InitializationMode,
        (State::EventMode | State::StepMode, false) => S2::StepComplete,
        (State::EventMode, true) => S2::EventMode,
        (State::ContinuousTimeMode, true) => S2::ContinuousTimeMode,
        (State::Terminated, _) => S2::Terminated,
        (State::ContinuousTimeMode, false) => return Err(
            "its state is Continuous-Time Mode, a Model Exchange state, but it has no Model Exchange bookkeeping \
             (me)"
                .into(),
        ),
        (State::StepMode, true) => {
            return Err("its state is Step Mode, a Co-Simulation state, but it has Model Exchange bookkeeping (me)".into())
        }
    };
    Ok(fmi2_state::Snapshot {
        state,
        time: snap.time,
        start_time: snap.start_time,
        stop_time: snap.stop_time,
        terminated: false,
        set_since_step: snap.set_since_step,
        after_set: false,
        values: snap.values.clone(),
        inputs: snap.inputs.clone(),
        model: snap.model.clone(),
        interface: match me {
            true => fmi2_slave::Interface::ModelExchange,
            false => fmi2_slave::Interface::CoSimulation,
        },
        me: snap.me.unwrap_or_default(),
    })
}

/// The checks of a state from outside: the FMI 2.0 layer's (finite numbers, parameters and
/// inputs within their ranges, a time line the state machine allows, the model consistent
/// with the values, [`Model::check_restored`]), then FMI 3.0's own fields against the state:
/// no input derivatives, clocks active only in Event Mode and only input clocks, the
/// instant's model in Event Mode only, and the event evaluated again from it giving the
/// state's model and values bit for bit.
pub fn check_snapshot<M: Model>(snap: &Snapshot<M>) -> Result<(), String> {
    let n = M::INFO.variables.len();
    if snap.values.real.len() != n || snap.inputs.len() != n {
        return Err(format!("its values are not a table of {n} variables"));
    }
    fmi2_state::check_snapshot(&as_fmi2(snap)?)?;
    let event = snap.state == State::EventMode;
    if event && !snap.event_mode_used {
        return Err("its state is Event Mode but event_mode_used is false".into());
    }
    for (var, p) in M::INFO.variables.iter().zip(&snap.inputs) {
        if p.d1 != 0.0 || p.d2 != 0.0 {
            return Err(format!(
                "the input polynomial of '{}' has derivatives: FMI 3.0 has no input derivatives",
                var.name
            ));
        }
    }
    if snap.set_since_step && snap.state != State::StepMode {
        return Err(format!("set_since_step in {}", snap.state.name()));
    }
    if snap.clocks.len() != M::CLOCKS.len() {
        return Err(format!(
            "its clocks are {}, this FMU has {}",
            snap.clocks.len(),
            M::CLOCKS.len()
        ));
    }
    // Co-Simulation with Event Mode, Step or Event Mode: the ticks the model holds from the
    // last fmi3DoStep are either active (still to be handled) or handled, never both nor
    // neither; a state without a tick has none handled.
    let ticking = snap.me.is_none()
        && snap.event_mode_used
        && matches!(snap.state, State::EventMode | State::StepMode);
    let ticked: Vec<bool> = M::CLOCKS
        .iter()
        .map(|c| {
            ticking && c.causality == Causality::Output && snap.model.output_clock_active(c.vr)
        })
        .collect();
    if snap.ticks_handled && !ticked.iter().any(|&t| t) {
        return Err(format!(
            "ticks_handled in {} with no output clock the model ticked",
            snap.state.name()
        ));
    }
    for ((c, &a), &t) in M::CLOCKS.iter().zip(&snap.clocks).zip(&ticked) {
        if t && a == snap.ticks_handled {
            return Err(format!(
                "clock '{}' (output) was ticked by the last fmi3DoStep and is {} in {} with ticks_handled = {}: \
                 a tick is active until fmi3UpdateDiscreteStates handles it, then inactive",
                c.name,
                if a { "active" } else { "inactive" },
                snap.state.name(),
                snap.ticks_handled
            ));
        }
        if !a {
            continue;
        }
        if c.causality == Causality::Input && !event {
            return Err(format!(
                "clock '{}' (input) is active in {}: input clocks are set in Event Mode only",
                c.name,
                snap.state.name()
            ));
        }
        // An output clock: ticked by the last fmi3DoStep (Co-Simulation with Event Mode),
        // active until fmi3UpdateDiscreteStates, in Step Mode until Event Mode is entered.
        if c.causality == Causality::Output {
            let mode_ok = snap.me.is_none()
                && snap.event_mode_used
                && matches!(snap.state, State::EventMode | State::StepMode);
            if !mode_ok || !snap.model.output_clock_active(c.vr) {
                return Err(format!(
                    "clock '{}' (output) is active in {}{}: an output clock is active only after the fmi3DoStep \
                     it ticked at, until fmi3UpdateDiscreteStates",
                    c.name,
                    snap.state.name(),
                    if mode_ok { ", but the model did not tick it" } else { "" }
                ));
            }
        }
    }
    if snap.me.is_some() {
        // Model Exchange: the event iteration is the FMI 2.0 layer's bookkeeping, checked
        // above; none of Co-Simulation's Event Mode fields is used.
        if !snap.event_mode_used {
            return Err("a Model Exchange state with event_mode_used false".into());
        }
        if snap.event_base.is_some()
            || snap.update_needed
            || snap.event_info != EventInfo::default()
        {
            return Err(
                "a Model Exchange state with Co-Simulation's Event Mode fields (event_base, update_needed, event_info)"
                    .into(),
            );
        }
        return Ok(());
    }
    if !event {
        if snap.event_base.is_some() {
            return Err(format!(
                "event_base (the model of an event's instant) in {}",
                snap.state.name()
            ));
        }
        if snap.update_needed {
            return Err(format!("update_needed in {}", snap.state.name()));
        }
        if snap.event_info != EventInfo::default() {
            return Err(format!("event_info in {}", snap.state.name()));
        }
        return Ok(());
    }
    if let Some(t) = snap.event_info.next_event_time {
        if !(t.is_finite() && t >= snap.time) {
            return Err(format!(
                "event_info.next_event_time = {} is not a finite time at or after time = {}",
                Num(t),
                Num(snap.time)
            ));
        }
    }
    let Some(base) = &snap.event_base else {
        return Err("its state is Event Mode without event_base (the model of the instant)".into());
    };
    // The instant's model: consistent with the parameters (its outputs are not the values':
    // the event may have changed its state since).
    base.check_restored(&snap.values, true)
        .map_err(|e| format!("event_base: {e}"))?;
    let active: Vec<Vr> = M::CLOCKS
        .iter()
        .zip(&snap.clocks)
        .filter(|(c, &a)| a && c.causality == Causality::Input)
        .map(|(c, _)| c.vr)
        .collect();
    let mut model = base.clone();
    let mut values = snap.values.clone();
    model
        .clock_event(&mut values, &active, snap.time, &Quiet)
        .map_err(|e| format!("its event evaluated from event_base fails: {e:?}"))?;
    if bytes_of(&values) != bytes_of(&snap.values) {
        return Err(
            "its values are not those the event gives from event_base with its clocks and inputs"
                .into(),
        );
    }
    if bytes_of(&model) != bytes_of(&snap.model) {
        return Err(
            "its model is not the one the event gives from event_base with its clocks and inputs"
                .into(),
        );
    }
    Ok(())
}

/// The events of a check are not logged.
struct Quiet;

impl fmi2_slave::EventLog for Quiet {
    fn events_enabled(&self) -> bool {
        false
    }
    fn event(&self, _: &str) {}
    fn warning(&self, _: &str) {}
}

/// The serialized form, for a bit-for-bit comparison (numbers are written so that they read
/// back exactly, `float_roundtrip`; -0.0 and 0.0 differ).
fn bytes_of<T: Serialize>(t: &T) -> Option<Vec<u8>> {
    serde_json::to_vec(t).ok()
}
