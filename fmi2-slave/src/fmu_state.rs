//! FMU states (fmi2GetFMUstate, fmi2SetFMUstate, fmi2SerializeFMUstate,
//! fmi2DeSerializeFMUstate): what a state holds, and its serialized form, plain JSON with a
//! format tag and version so that a state continues bit for bit in another process.

use serde::{Deserialize, Serialize};

use crate::instance::{Instance, LogSink};
use crate::model::{InputPolynomial, Model, Values};
use crate::state::{Call, CallResult, Refused, State};
use crate::variables::{Causality, VarType, Variability};
use crate::Num;

/// Everything that an FMU state captures (fmi2GetFMUstate / fmi2SerializeFMUstate).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Snapshot<M> {
    pub state: State,
    pub time: f64,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub terminated: bool,
    /// An input was set at this communication point (Step Complete) since the last step.
    #[serde(default)]
    pub set_since_step: bool,
    /// The outputs in `values` were recomputed for the inputs as set (a get after a set,
    /// [`Model::outputs_after_set`]), not those of the last step.
    #[serde(default)]
    pub after_set: bool,
    pub values: Values,
    pub inputs: Vec<InputPolynomial>,
    pub model: M,
    /// The interface of the instance that saved the state (states of one interface are refused
    /// by the other).
    #[serde(default)]
    pub interface: crate::state::Interface,
    /// The Model Exchange bookkeeping (unused in Co-Simulation).
    #[serde(default)]
    pub me: crate::me::MeSnapshot,
}

/// The envelope of a serialized FMU state: plain JSON with a format tag and version.
#[derive(Serialize, Deserialize)]
struct SerializedState<M> {
    format: String,
    version: u32,
    model_identifier: String,
    guid: String,
    snapshot: Snapshot<M>,
}

pub const STATE_FORMAT: &str = "fmi2-slave FMU state";
/// Raised whenever the serialized form of a model's state changes: a state of another version
/// is refused with both versions named (version 2: the controller's settings, learner and
/// safeguard as separate parts; version 3: the controller's test of the master's order and
/// the safeguard's best finished cycle, the reference of its cost bound; ME states; version 4:
/// the controller's Model Exchange flag; version 5: learner 3's running θ is that of the gains
/// the safeguard ran, not its proposal).
pub const STATE_VERSION: u32 = 5;

impl<M: Model, L: LogSink> Instance<M, L> {
    pub fn snapshot(&mut self) -> CallResult<Snapshot<M>> {
        self.check_named(Call::FmuState, "fmi2GetFMUstate")?;
        // Model Exchange: the values of the current time, states and inputs, so that the state
        // is consistent (a state outside the model's domain is saved as it is).
        if self.me_stale
            && self.interface == crate::state::Interface::ModelExchange
            && matches!(
                self.snapshot.state,
                State::EventMode | State::ContinuousTimeMode | State::Terminated
            )
        {
            let s = &mut self.snapshot;
            if s.model.me_values(&mut s.values, s.time).is_ok() {
                self.me_stale = false;
            }
        }
        Ok(self.snapshot.clone())
    }

    pub fn restore(&mut self, snap: &Snapshot<M>) -> CallResult {
        self.check_named(Call::FmuState, "fmi2SetFMUstate")?;
        if snap.values.real.len() != M::INFO.variables.len()
            || snap.inputs.len() != M::INFO.variables.len()
        {
            return Err(self.error("fmi2SetFMUstate: the FMU state does not belong to this model"));
        }
        if snap.interface != self.interface {
            return Err(self.error(format!(
                "fmi2SetFMUstate: the FMU state was saved by a {} instance, this one is {}",
                snap.interface.name(),
                self.interface.name()
            )));
        }
        // The whole state comes back, including whether inputs were set since the last step.
        self.snapshot = snap.clone();
        self.dirty = true;
        self.me_stale = true;
        self.outputs_after_set = self.snapshot.after_set;
        Ok(())
    }

    pub fn serialize_snapshot(&mut self, snap: &Snapshot<M>) -> CallResult<Vec<u8>> {
        self.check_named(Call::FmuState, "fmi2SerializeFMUstate")?;
        let env = SerializedState {
            format: STATE_FORMAT.to_string(),
            version: STATE_VERSION,
            model_identifier: M::INFO.model_identifier.to_string(),
            guid: self.guid.clone(),
            snapshot: snap.clone(),
        };
        serde_json::to_vec(&env).map_err(|e| self.error(format!("fmi2SerializeFMUstate: {e}")))
    }

    /// Refuse a serialized state: fmi2Error, and the instance enters the Error state like after
    /// any other fmi2Error. FMI 2.0.5 §2.1.3 allows fmi2Discard only for the functions it lists
    /// (fmi2DeSerializeFMUstate is not one) and says of fmi2Error that "the simulation cannot be
    /// continued with this FMU instance"; §2.1.8 and the state table of §4.2.4 leave
    /// fmi2SetFMUstate, fmi2Reset and fmi2FreeInstance in the Error state, so a master recovers
    /// with a state it saved before (the instance's own content is untouched: the bytes were
    /// checked before they became part of it).
    fn refuse_state(&mut self, message: impl AsRef<str>) -> Refused {
        self.error(message)
    }

    pub fn deserialize_snapshot(&mut self, bytes: &[u8]) -> CallResult<Snapshot<M>> {
        const CALL: &str = "fmi2DeSerializeFMUstate";
        self.check_named(Call::FmuState, CALL)?;
        // The size first: nothing is parsed of bytes no honest state of this model reaches.
        let limit = max_state_bytes::<M>();
        if bytes.len() > limit {
            return Err(self.refuse_state(format!(
                "{CALL}: {} bytes, more than the {limit} bytes a serialized state of this FMU may have \
                 ({STATE_SIZE_FACTOR} times the largest honest state's bound)",
                bytes.len()
            )));
        }
        // The document's structure (serde_json refuses nesting deeper than 128), then the state;
        // every field of the document must be one of the state's (nothing is accepted and ignored).
        let raw: serde_json::Value = serde_json::from_slice(bytes).map_err(|e| {
            self.refuse_state(format!("{CALL}: not a serialized state of this FMU: {e}"))
        })?;
        let env: SerializedState<M> = serde_json::from_value(raw.clone()).map_err(|e| {
            self.refuse_state(format!("{CALL}: not a serialized state of this FMU: {e}"))
        })?;
        if env.format != STATE_FORMAT || env.version != STATE_VERSION {
            return Err(self.refuse_state(format!(
                "{CALL}: format '{}' version {} is not '{STATE_FORMAT}' version {STATE_VERSION}",
                short(&env.format),
                env.version
            )));
        }
        if env.model_identifier != M::INFO.model_identifier || env.guid != self.guid {
            return Err(self.refuse_state(format!(
                "{CALL}: the state was saved by '{}' {}, not by this FMU ({} {}): its model_identifier/guid \
                 name another FMU or another build",
                short(&env.model_identifier), short(&env.guid), M::INFO.model_identifier, self.guid
            )));
        }
        let typed =
            serde_json::to_value(&env).map_err(|e| self.refuse_state(format!("{CALL}: {e}")))?;
        if let Err(path) = no_unknown_fields(&raw, &typed, String::new()) {
            return Err(self.refuse_state(format!(
                "{CALL}: the state is refused: '{}' is not a field of this FMU's state",
                short(&path)
            )));
        }
        if let Err(why) = check_snapshot(&env.snapshot) {
            return Err(self.refuse_state(format!("{CALL}: the state is refused: {why}")));
        }
        Ok(env.snapshot)
    }
}

/// The bound on a serialized state's size is this many times [`honest_state_bytes`].
pub const STATE_SIZE_FACTOR: usize = 4;

/// The most bytes fmi2DeSerializeFMUstate reads: [`STATE_SIZE_FACTOR`] times the size of the
/// model's serialized start state plus the room the model declares for what grows in a run
/// ([`Model::STATE_GROWTH_BYTES`]).
pub fn max_state_bytes<M: Model>() -> usize {
    STATE_SIZE_FACTOR * honest_state_bytes::<M>()
}

/// An upper bound of an honest serialized state's size: the start state's size, with every
/// number written at its longest (24 bytes), plus [`Model::STATE_GROWTH_BYTES`].
pub fn honest_state_bytes<M: Model>() -> usize {
    crate::instance::start_state_bytes::<M>() + M::STATE_GROWTH_BYTES
}

/// The size of `snap` serialized with the envelope, every number counted at its longest (24
/// bytes: `-1.2345678901234567e-308`), every string at its length plus 64 (a GUID, an enum
/// variant's name).
pub(crate) fn start_state_bytes<M: Model>(snap: &Snapshot<M>, guid: &str) -> usize {
    let env = SerializedState {
        format: STATE_FORMAT.to_string(),
        version: STATE_VERSION,
        model_identifier: M::INFO.model_identifier.to_string(),
        guid: guid.to_string(),
        snapshot: snap.clone(),
    };
    serde_json::to_value(&env).map_or(0, |v| longest_bytes(&v))
}

/// The size of a JSON document with every number counted at its longest (24 bytes:
/// `-1.2345678901234567e-308`) and every string at its length plus 64 (a GUID, an enum
/// variant's name): the bound of [`start_state_bytes`], shared with the FMI 3.0 layer.
pub fn longest_bytes(v: &serde_json::Value) -> usize {
    use serde_json::Value;
    match v {
        Value::Null | Value::Bool(_) => 5,
        Value::Number(_) => 24,
        Value::String(s) => s.len() + 2 + 64,
        Value::Array(a) => 2 + a.iter().map(|x| longest_bytes(x) + 1).sum::<usize>(),
        Value::Object(m) => {
            2 + m
                .iter()
                .map(|(k, x)| k.len() + 4 + longest_bytes(x))
                .sum::<usize>()
        }
    }
}

/// A message's excerpt of a string from outside: at most 80 characters.
pub fn short(s: &str) -> String {
    match s.char_indices().nth(80) {
        Some((i, _)) => format!("{}... ({} bytes)", &s[..i], s.len()),
        None => s.to_string(),
    }
}

/// `Err(path)` of the first field of `raw` (the document as parsed) that `typed` (the state as
/// it serializes again) does not have: a field the state would accept and ignore.
pub fn no_unknown_fields(
    raw: &serde_json::Value,
    typed: &serde_json::Value,
    path: String,
) -> Result<(), String> {
    use serde_json::Value;
    match (raw, typed) {
        (Value::Object(r), Value::Object(t)) => {
            for (k, x) in r {
                let p = format!("{path}/{k}");
                match t.get(k) {
                    Some(y) => no_unknown_fields(x, y, p)?,
                    None => return Err(p),
                }
            }
            Ok(())
        }
        (Value::Array(r), Value::Array(t)) => {
            for (i, (x, y)) in r.iter().zip(t).enumerate() {
                no_unknown_fields(x, y, format!("{path}/{i}"))?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// The checks of a state from outside: what the calls that could have produced it enforce
/// (finite numbers, every parameter and input within its declared range, a time line the
/// state machine allows, input polynomials that continue the inputs' values), then the model's
/// own consistency with its values ([`Model::check_restored`]): every output and calculated
/// parameter must be what the model computes.
pub fn check_snapshot<M: Model>(snap: &Snapshot<M>) -> Result<(), String> {
    let vars = M::INFO.variables;
    let n = vars.len();
    let v = &snap.values;
    if v.real.len() != n || v.integer.len() != n || v.boolean.len() != n || v.string.len() != n {
        return Err(format!("its values are not a table of {n} variables"));
    }
    if snap.inputs.len() != n {
        return Err(format!("its input polynomials are not {n}"));
    }
    if snap.interface.states() & snap.state.bit() == 0 {
        return Err(format!(
            "its state machine state {:?} is not one of {}",
            snap.state,
            snap.interface.name()
        ));
    }
    let initialized = match snap.state {
        State::Instantiated | State::InitializationMode => false,
        State::StepComplete
        | State::StepFailed
        | State::Terminated
        | State::EventMode
        | State::ContinuousTimeMode => true,
        other => {
            return Err(format!(
                "its state machine state is {other:?}: a state saved there cannot be continued"
            ))
        }
    };
    if snap.interface == crate::state::Interface::ModelExchange {
        crate::me::check_me_snapshot(snap)?;
    } else if snap.me != crate::me::MeSnapshot::default() {
        return Err("a Co-Simulation state with Model Exchange bookkeeping".into());
    }
    if !(snap.time.is_finite() && snap.start_time.is_finite()) {
        return Err(format!(
            "time = {}, start_time = {}",
            Num(snap.time),
            Num(snap.start_time)
        ));
    }
    let tol = 1e-9 * snap.time.abs().max(1.0);
    if snap.time < snap.start_time - tol {
        return Err(format!(
            "time = {} is before start_time = {}",
            Num(snap.time),
            Num(snap.start_time)
        ));
    }
    if let Some(stop) = snap.stop_time {
        if !(stop.is_finite() && stop >= snap.start_time && snap.time <= stop + tol) {
            return Err(format!(
                "stop_time = {} with start_time = {} and time = {}",
                Num(stop),
                Num(snap.start_time),
                Num(snap.time)
            ));
        }
    }
    if !initialized && snap.time != snap.start_time {
        return Err(format!(
            "time = {} before initialization (start_time = {})",
            Num(snap.time),
            Num(snap.start_time)
        ));
    }
    if snap.set_since_step && snap.state != State::StepComplete {
        return Err(format!("set_since_step in state {:?}", snap.state));
    }
    if snap.after_set && !snap.set_since_step {
        return Err("after_set without an input set since the step".into());
    }
    // terminated is set by a discarded step (StepFailed) and kept through fmi2Terminate.
    if snap.terminated && !matches!(snap.state, State::StepFailed | State::Terminated) {
        return Err(format!("terminated in state {:?}", snap.state));
    }
    for var in vars {
        let i = var.vr as usize;
        let name = var.name;
        // The slots of the other types are unused: as the start state has them.
        let unused = (var.ty != VarType::Real && v.real[i].to_bits() != 0)
            || (var.ty != VarType::Integer && v.integer[i] != 0)
            || (var.ty != VarType::Boolean && v.boolean[i])
            || (var.ty != VarType::String && !v.string[i].is_empty());
        if unused {
            return Err(format!(
                "the unused slots of '{name}' (a {} variable) hold values",
                var.ty.xml_name()
            ));
        }
        match var.ty {
            VarType::Real => {
                let x = v.real[i];
                if !x.is_finite() {
                    return Err(format!("'{name}' = {x} is not finite"));
                }
                let settable = matches!(var.causality, Causality::Parameter | Causality::Input);
                if settable && (var.min.is_some_and(|m| x < m) || var.max.is_some_and(|m| x > m)) {
                    return Err(format!(
                        "'{name}' = {} is outside [{}, {}]",
                        Num(x),
                        Num(var.min.unwrap_or(f64::NEG_INFINITY)),
                        Num(var.max.unwrap_or(f64::INFINITY))
                    ));
                }
                let p = &snap.inputs[i];
                if !(p.value.is_finite()
                    && p.t0.is_finite()
                    && p.d1.is_finite()
                    && p.d2.is_finite())
                {
                    return Err(format!(
                        "the input polynomial of '{name}' is not finite: {p:?}"
                    ));
                }
                if var.causality == Causality::Input && p.value != x {
                    return Err(format!(
                        "the input polynomial of '{name}' starts at {} but its value is {}",
                        Num(p.value),
                        Num(x)
                    ));
                }
                if var.causality != Causality::Input && (p.d1 != 0.0 || p.d2 != 0.0) {
                    return Err(format!(
                        "'{name}' is not an input but has input derivatives"
                    ));
                }
            }
            VarType::Integer => {
                let x = v.integer[i] as f64;
                if matches!(var.causality, Causality::Parameter | Causality::Input)
                    && (var.min.is_some_and(|m| x < m) || var.max.is_some_and(|m| x > m))
                {
                    return Err(format!(
                        "'{name}' = {x} is outside [{}, {}]",
                        Num(var.min.unwrap_or(f64::NEG_INFINITY)),
                        Num(var.max.unwrap_or(f64::INFINITY))
                    ));
                }
            }
            VarType::Boolean | VarType::String => {}
        }
        if var.variability == Variability::Constant {
            if let Some(start) = var.start {
                if !start.equals(v, i) {
                    return Err(format!("the constant '{name}' was changed"));
                }
            }
        }
    }
    let model_exchange = snap.interface == crate::state::Interface::ModelExchange;
    snap.model.check_restored_interface(model_exchange)?;
    let mut derived = snap.model.check_restored(v, initialized)?;
    if initialized {
        snap.model.check_restored_time(snap.time)?;
    }
    if initialized && model_exchange {
        // Model Exchange: the outputs are those of the state's time, continuous states and
        // inputs (they may depend on time: the controller's). A state whose outputs the model
        // cannot compute (outside its domain, saved as it is) keeps its own: after a restore
        // every get in Event or Continuous-Time Mode recomputes them and refuses with the
        // model's reason, so they are never passed on.
        let mut at_time = derived.clone();
        match snap.model.me_values(&mut at_time, snap.time) {
            Ok(()) => derived = at_time,
            Err(_) => {
                for var in vars.iter().filter(|x| x.causality == Causality::Output) {
                    let i = var.vr as usize;
                    derived.real[i] = v.real[i];
                    derived.integer[i] = v.integer[i];
                    derived.boolean[i] = v.boolean[i];
                    derived.string[i].clone_from(&v.string[i]);
                }
            }
        }
    }
    if initialized {
        if snap.after_set {
            // After a get that followed a set the outputs, and their derivatives, are
            // recomputed for the inputs as set: the state's must be the recomputed ones.
            let mut recomputed = snap.model.clone();
            recomputed.outputs_after_set(&mut derived)?;
            for var in vars
                .iter()
                .filter(|x| x.causality == Causality::Output && x.ty == VarType::Real)
            {
                for order in 1..=M::INFO.capabilities.max_output_derivative_order {
                    let given = snap.model.output_derivative(v, var.vr, order);
                    let computed = recomputed.output_derivative(&derived, var.vr, order);
                    if given.map(f64::to_bits) != computed.map(f64::to_bits) {
                        return Err(format!(
                            "its derivative of order {order} of '{}' is not what its model state gives for the inputs \
                             as set",
                            var.name
                        ));
                    }
                }
            }
        }
        compare_derived(vars, v, &derived)?;
    }
    Ok(())
}

/// Every output and calculated parameter of `values` equal (bit for bit) to `derived`.
fn compare_derived(
    vars: &[crate::Variable],
    values: &Values,
    derived: &Values,
) -> Result<(), String> {
    for var in vars {
        if !matches!(
            var.causality,
            Causality::Output | Causality::CalculatedParameter
        ) {
            continue;
        }
        let i = var.vr as usize;
        let same = match var.ty {
            VarType::Real => values.real[i].to_bits() == derived.real[i].to_bits(),
            VarType::Integer => values.integer[i] == derived.integer[i],
            VarType::Boolean => values.boolean[i] == derived.boolean[i],
            VarType::String => values.string[i] == derived.string[i],
        };
        if !same {
            return Err(format!(
                "its value of '{}' is not what its model state gives (the values and the model disagree)",
                var.name
            ));
        }
    }
    Ok(())
}
