//! What an FMU supplies to the shared layer: its description (identity, capabilities, the
//! variable table) and its equations (the [`Model`] trait). Nothing here touches the C ABI.

use serde::{de::DeserializeOwned, Deserialize, Serialize};

use crate::clock::Clock;
use crate::variables::{Start, VarType, Variable, Vr};

/// Capabilities that vary between FMUs. The layer always provides variable communication step
/// sizes, FMU state get/set/serialize, and does not use the memory-management callbacks.
#[derive(Clone, Copy, Debug)]
pub struct Capabilities {
    /// `canInterpolateInputs`: fmi2SetRealInputDerivatives is honoured (orders 1 and 2).
    pub can_interpolate_inputs: bool,
    /// `maxOutputDerivativeOrder`: fmi2GetRealOutputDerivatives answers up to this order.
    pub max_output_derivative_order: u32,
}

#[derive(Clone, Copy, Debug)]
pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub tolerance: f64,
    pub step_size: f64,
}

/// Who the model is. One `const` of this per FMU.
#[derive(Clone, Copy, Debug)]
pub struct ModelInfo {
    pub model_identifier: &'static str,
    pub model_name: &'static str,
    pub description: &'static str,
    pub author: &'static str,
    pub version: &'static str,
    pub variables: &'static [Variable],
    pub capabilities: Capabilities,
    pub default_experiment: DefaultExperiment,
    /// Log categories beyond the standard ones: (name, description).
    pub extra_log_categories: &'static [(&'static str, &'static str)],
    /// HTML fragment (paragraphs) for `documentation/index.html`, placed before the variable table.
    pub documentation_html: &'static str,
}

impl ModelInfo {
    pub fn variable(&self, vr: Vr) -> Option<&'static Variable> {
        self.variables.get(vr as usize)
    }

    pub fn by_name(&self, name: &str) -> Option<&'static Variable> {
        self.variables.iter().find(|v| v.name == name)
    }
}

/// The values of all variables, indexed by value reference (each vector has one slot per
/// variable; only the slots of the matching type are used).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Values {
    pub real: Vec<f64>,
    pub integer: Vec<i32>,
    pub boolean: Vec<bool>,
    pub string: Vec<String>,
}

impl Values {
    /// The start values of a table; variables without a start value begin at 0 / false / "".
    pub fn from_start(vars: &[Variable]) -> Self {
        let n = vars.len();
        let mut v = Values {
            real: vec![0.0; n],
            integer: vec![0; n],
            boolean: vec![false; n],
            string: vec![String::new(); n],
        };
        for var in vars {
            let i = var.vr as usize;
            match (var.ty, var.start) {
                (VarType::Real, Some(Start::Real(x))) => v.real[i] = x,
                (VarType::Integer, Some(Start::Integer(x))) => v.integer[i] = x,
                (VarType::Boolean, Some(Start::Boolean(x))) => v.boolean[i] = x,
                (VarType::String, Some(Start::String(x))) => v.string[i] = x.to_string(),
                _ => {}
            }
        }
        v
    }

    #[inline]
    pub fn r(&self, vr: Vr) -> f64 {
        self.real[vr as usize]
    }

    #[inline]
    pub fn set_r(&mut self, vr: Vr, x: f64) {
        self.real[vr as usize] = x;
    }

    #[inline]
    pub fn i(&self, vr: Vr) -> i32 {
        self.integer[vr as usize]
    }

    #[inline]
    pub fn set_i(&mut self, vr: Vr, x: i32) {
        self.integer[vr as usize] = x;
    }

    #[inline]
    pub fn b(&self, vr: Vr) -> bool {
        self.boolean[vr as usize]
    }

    #[inline]
    pub fn set_b(&mut self, vr: Vr, x: bool) {
        self.boolean[vr as usize] = x;
    }
}

/// A Real input over a communication step: the value set at `t0` extrapolated with the
/// derivatives given by fmi2SetRealInputDerivatives, u(t) = u + u'·(t − t0) + u''·(t − t0)²/2.
/// Setting the value again without derivatives makes them zero.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct InputPolynomial {
    pub value: f64,
    pub t0: f64,
    pub d1: f64,
    pub d2: f64,
}

impl InputPolynomial {
    #[inline]
    pub fn at(&self, t: f64) -> f64 {
        self.at_offset(t - self.t0)
    }

    /// The value a time `tau` after t0.
    #[inline]
    pub fn at_offset(&self, tau: f64) -> f64 {
        self.value + tau * (self.d1 + 0.5 * tau * self.d2)
    }

    /// fmi2SetRealInputDerivatives at time `t`: the derivative of `order` (1 or 2) is `x`;
    /// a polynomial set at another time restarts from its current value at `t`.
    pub fn set_derivative(&mut self, t: f64, order: i32, x: f64) {
        if self.t0 != t {
            *self = InputPolynomial {
                value: self.at(t),
                t0: t,
                d1: 0.0,
                d2: 0.0,
            };
        }
        if order == 1 {
            self.d1 = x;
        } else {
            self.d2 = x;
        }
    }
}

/// Where event messages go. Formatting happens only when the category is enabled, so a
/// model can call this on its hot path.
pub trait EventLog {
    fn events_enabled(&self) -> bool;
    fn event(&self, message: &str);
    /// Something the user must know although the step succeeds (status fmi2Warning in the
    /// log, category logStatusWarning). Default: dropped.
    fn warning(&self, _message: &str) {}
}

/// A step that could not be completed.
#[derive(Clone, Debug, PartialEq)]
pub enum StepError {
    /// The physics left its valid domain; the model state is the one at the start of the
    /// step, the FMU reports fmi2Discard and fmi2Terminated = true.
    Discard(String),
    /// Something the model cannot recover from: fmi2Error.
    Error(String),
}

/// The Model Exchange side of a model ([`Model::MODEL_EXCHANGE`]). The continuous states are
/// the variables the table's derivatives (`Variable::derivative`) name, in the table order of
/// the derivatives.
#[derive(Clone, Copy, Debug)]
pub struct ModelExchange {
    /// `numberOfEventIndicators`.
    pub event_indicators: usize,
}

/// What fmi2NewDiscreteStates reports (fmi2EventInfo).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EventInfo {
    pub new_discrete_states_needed: bool,
    pub terminate_simulation: bool,
    pub nominals_of_continuous_states_changed: bool,
    pub values_of_continuous_states_changed: bool,
    /// `nextEventTimeDefined` and `nextEventTime`.
    pub next_event_time: Option<f64>,
}

/// The equations of an FMU. The layer owns the values and the state machine and calls these.
pub trait Model: Clone + Serialize + DeserializeOwned + Sized + 'static {
    const INFO: ModelInfo;

    /// How many bytes a serialized state may grow beyond the start state's (with every number
    /// at its longest) in a run: the room for what grows (histories, buffers). The layer refuses
    /// a serialized state longer than [`crate::fmu_state::STATE_SIZE_FACTOR`] times the two
    /// together before parsing it. Default: 4096.
    const STATE_GROWTH_BYTES: usize = 4096;

    /// A model in its start state, built from the start values.
    fn new(values: &Values) -> Self;

    /// Compute calculated parameters, the initial internal state and the outputs from the
    /// current parameters and inputs. Called in Initialization Mode before a get that needs
    /// fresh values and at fmi2ExitInitializationMode. Errors name the offending variable.
    fn initialize(&mut self, values: &mut Values, start_time: f64) -> Result<(), String>;

    /// Advance from `t` to `t + h` with the inputs in `values` (Real inputs as polynomials in
    /// `inputs`, indexed by value reference), then write the outputs into `values`.
    /// On `Err` the model and `values` must be left as they were (the layer does not copy
    /// them, so that doStep never allocates).
    fn do_step(
        &mut self,
        values: &mut Values,
        inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError>;

    /// d^order/dt^order of a Real output at the current communication point.
    fn output_derivative(&self, _values: &Values, vr: Vr, order: u32) -> Result<f64, String> {
        Err(format!(
            "no derivative of order {order} for value reference {vr}"
        ))
    }

    /// A state restored from outside (fmi2DeSerializeFMUstate) is input like any other: check
    /// that this model is one the calls could have produced from `values`, whose parameters
    /// and inputs the layer has already checked against the variable table. `initialized`:
    /// the state is past Initialization Mode (before, initialization rebuilds the model from
    /// the values). Return the values with every output and calculated parameter as this
    /// model computes them; the layer refuses the state if they differ from the state's.
    /// Errors name the field.
    fn check_restored(&self, values: &Values, initialized: bool) -> Result<Values, String>;

    /// A restored state against the interface it was saved by (`model_exchange`: by an
    /// fmi2ModelExchange instance): `Err` (naming the field) if the model holds what only the
    /// other interface produces. Default: nothing depends on the interface.
    fn check_restored_interface(&self, _model_exchange: bool) -> Result<(), String> {
        Ok(())
    }

    /// A restored state against its time `t` (the layer's, initialized states only): `Err`
    /// (naming the field) if the model holds a time that is not the state's. Default: the
    /// model holds no time of its own to compare.
    fn check_restored_time(&self, _t: f64) -> Result<(), String> {
        Ok(())
    }

    /// Model Exchange: `Some` if the model can be instantiated as fmi2ModelExchange. The
    /// methods `me_*` below are then its equations; their defaults serve a model without
    /// continuous states.
    const MODEL_EXCHANGE: Option<ModelExchange> = None;

    /// The continuous state vector (nx values, the order of the derivatives in the table).
    fn me_states(&self, _x: &mut [f64]) {}

    /// Set the continuous state vector (finite values; the layer has checked them).
    fn me_set_states(&mut self, _x: &[f64]) {}

    /// The nominal values of the continuous states (positive), default 1.
    fn me_nominals(&self, nominal: &mut [f64]) {
        nominal.fill(1.0);
    }

    /// The state derivatives at time `t` for the current states and the inputs in `values`.
    /// `Err`: the state is outside the model's domain (fmi2Discard, with the message logged).
    fn me_derivatives(&self, _values: &Values, _t: f64, _dx: &mut [f64]) -> Result<(), String> {
        Ok(())
    }

    /// The event indicators at time `t` (their zero crossings are the state events).
    fn me_event_indicators(&self, _values: &Values, _t: f64, _z: &mut [f64]) -> Result<(), String> {
        Ok(())
    }

    /// Write the outputs and the other calculated variables at time `t` for the current states
    /// and the inputs in `values` (Event and Continuous-Time Mode). `Err` as for
    /// [`Model::me_derivatives`].
    fn me_values(&self, _values: &mut Values, _t: f64) -> Result<(), String> {
        Ok(())
    }

    /// fmi2EnterEventMode at time `t`, with the inputs as the master last set them in
    /// Continuous-Time Mode (the left limit of the event): a model that needs the values before
    /// the event (whatever the master sets during the event iteration) keeps them here.
    fn me_enter_event_mode(&mut self, _values: &Values, _t: f64) {}

    /// fmi2NewDiscreteStates at time `t`: the discrete update of an event (a time event, a state
    /// event, an input changed in Event Mode, or the initial event after initialization).
    /// `StepError::Error` refuses the call with fmi2Error.
    fn me_event(
        &mut self,
        _values: &mut Values,
        _t: f64,
        _log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        Ok(EventInfo::default())
    }

    /// Outputs (and output derivatives) consistent with inputs set at the current
    /// communication point, for a master that reads them before the next doStep (FMI 2.0
    /// §4.2.1 does not allow the master to; some do). Must not change what the next doStep
    /// computes. Default: the outputs do not depend directly on the inputs.
    fn outputs_after_set(&mut self, _values: &mut Values) -> Result<(), String> {
        Ok(())
    }

    /// The clocks of the model, served by the FMI 3.0 layer only ([`crate::clock`]): FMI 2.0
    /// never sees them. Default: none.
    const CLOCKS: &'static [Clock] = &[];

    /// FMI 3.0 Event Mode: the discrete update at time `t` (fmi3UpdateDiscreteStates, or a get
    /// during the event iteration), with the input clocks of `active` (value references of
    /// [`Model::CLOCKS`]) active and the inputs in `values` as the importer set them. The
    /// layer calls it on the model as it was when the event began (or at the last
    /// fmi3UpdateDiscreteStates), so that an iteration with other inputs starts afresh. Write
    /// the outputs into `values`. `StepError::Discard`: the inputs give no valid outputs
    /// (fmi3Discard); `StepError::Error`: fmi3Error. Default: a model without clocks
    /// recomputes the outputs that depend directly on the inputs
    /// ([`Model::outputs_after_set`]); a clock it does not handle is an error.
    fn clock_event(
        &mut self,
        values: &mut Values,
        active: &[Vr],
        _t: f64,
        _log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        if !active.is_empty() {
            return Err(StepError::Error(format!(
                "the model handles no clock, and the clocks with value references {active:?} are active"
            )));
        }
        self.outputs_after_set(values).map_err(StepError::Error)?;
        Ok(EventInfo::default())
    }

    /// FMI 3.0 Co-Simulation: whether the output clock `clock` (a value reference of
    /// [`Model::CLOCKS`] with causality output) ticks at the end of the last [`Model::do_step`],
    /// as that step left the model. The layer asks after every successful fmi3DoStep: a tick
    /// activates the clock and the step returns eventHandlingNeeded, and the clock stays active
    /// until fmi3UpdateDiscreteStates deactivates it (`2_3_common_states.adoc:575`). It must
    /// depend on the model alone (the layer checks a restored state's active output clocks
    /// with it), and stay what it was after the step until the next one. Default: no tick.
    fn output_clock_active(&self, _clock: Vr) -> bool {
        false
    }
}
