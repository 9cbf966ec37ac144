//! FMU states (fmi2GetFMUstate, fmi2SetFMUstate, fmi2SerializeFMUstate,
//! fmi2DeSerializeFMUstate): what a state holds, and its serialized form, plain JSON with a
//! format tag and version so that a state continues bit for bit in another process.

use serde::{Deserialize, Serialize};

use crate::instance::{Instance, LogSink};
use crate::model::{InputPolynomial, Model, Values};
use crate::state::{Call, CallResult, State};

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
    pub values: Values,
    pub inputs: Vec<InputPolynomial>,
    pub model: M,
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
pub const STATE_VERSION: u32 = 1;

impl<M: Model, L: LogSink> Instance<M, L> {
    pub fn snapshot(&mut self) -> CallResult<Snapshot<M>> {
        self.check_named(Call::FmuState, "fmi2GetFMUstate")?;
        Ok(self.snapshot.clone())
    }

    pub fn restore(&mut self, snap: &Snapshot<M>) -> CallResult {
        self.check_named(Call::FmuState, "fmi2SetFMUstate")?;
        if snap.values.real.len() != M::INFO.variables.len()
            || snap.inputs.len() != M::INFO.variables.len()
        {
            return Err(self.error("fmi2SetFMUstate: the FMU state does not belong to this model"));
        }
        // The whole state comes back, including whether inputs were set since the last step.
        self.snapshot = snap.clone();
        self.dirty = true;
        self.outputs_after_set = false;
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

    pub fn deserialize_snapshot(&mut self, bytes: &[u8]) -> CallResult<Snapshot<M>> {
        const CALL: &str = "fmi2DeSerializeFMUstate";
        self.check_named(Call::FmuState, CALL)?;
        let env: SerializedState<M> = serde_json::from_slice(bytes)
            .map_err(|e| self.error(format!("{CALL}: not a serialized state of this FMU: {e}")))?;
        if env.format != STATE_FORMAT || env.version != STATE_VERSION {
            return Err(self.error(format!(
                "{CALL}: format '{}' version {} is not '{STATE_FORMAT}' version {STATE_VERSION}",
                env.format, env.version
            )));
        }
        if env.model_identifier != M::INFO.model_identifier || env.guid != self.guid {
            return Err(self.error(format!(
                "{CALL}: the state was saved by '{}' {} , not by this FMU",
                env.model_identifier, env.guid
            )));
        }
        Ok(env.snapshot)
    }
}
