//! One FMU instance: the value store, the model and the state machine of [`crate::state`], in
//! safe Rust. Every rule of the standard lives here, the Error state included: the C ABI in
//! [`crate::ffi`] only converts arguments, catches panics and calls these methods, so a master
//! driving an `Instance` directly sees exactly what a master of the shared library sees.

use std::any::TypeId;
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

pub use crate::fmu_state::{Snapshot, STATE_FORMAT, STATE_VERSION};
use crate::model::{InputPolynomial, Model, StepError, Values};
pub use crate::state::{Call, CallResult, Interface, Refused, State, Status, StatusKind};
use crate::variables::{Causality, VarType, Vr};
use State::*;

pub(crate) use crate::log::{CallLog, Events};
pub use crate::log::{LogSink, LOG_CALLS_VARIABLE, STANDARD_LOG_CATEGORIES};

/// Tolerance for "the communication point continues the last step" (relative to time).
const TIME_TOLERANCE: f64 = 1e-9;

pub struct Instance<M: Model, L: LogSink> {
    pub instance_name: String,
    pub guid: String,
    pub(crate) sink: L,
    pub(crate) logging_on: bool,
    /// Enabled categories, by position in [`Instance::categories`].
    pub(crate) enabled: Vec<bool>,
    pub(crate) categories: Vec<&'static str>,
    /// Whether logEvents messages are delivered (cached from the two fields above).
    pub(crate) log_events: bool,
    /// The call log (logCalls).
    pub(crate) calls: CallLog,
    /// The reason of the last refusal, for the call log's line of the refused call.
    pub(crate) refusal: Option<String>,
    /// Per value reference: type and settability bits, so that the hot get/set path does not
    /// read the variable table (see [`flags`]).
    flags: &'static [u8],
    /// The Real outputs with a declared range.
    pub(crate) bounded_outputs: &'static [&'static crate::Variable],
    /// The continuous states and their derivatives ([`states_of`]), kept here so that the
    /// calls of Continuous-Time Mode do not look them up.
    pub(crate) states: &'static [(Vr, Vr)],
    pub(crate) dirty: bool,
    /// The outputs were recomputed for the inputs set since the last step, and no input
    /// changed since (the snapshot's `after_set` then says the outputs are the recomputed ones).
    pub(crate) outputs_after_set: bool,
    /// The warning about a get after a set was given.
    after_set_warned: bool,
    /// The warning about an output beyond its declared range was given (and the output has not
    /// been back within since).
    pub(crate) out_of_range_warned: bool,
    pub(crate) snapshot: Snapshot<M>,
    /// The interface this instance was instantiated for.
    pub(crate) interface: Interface,
    /// Model Exchange: the outputs and calculated variables in the values are stale (a time,
    /// a state or an input was set since they were computed).
    pub(crate) me_stale: bool,
}

/// What the layer derives from a model's constant description: computed once per model type
/// and process (the GUID renders the whole modelDescription; the table check is quadratic).
struct Derived {
    guid: String,
    /// The serialized start state's size with every number at its longest.
    start_state_bytes: usize,
    table: Result<(), String>,
    flags: Vec<u8>,
    /// The Real outputs with a declared range (checked after every step).
    bounded_outputs: Vec<&'static crate::Variable>,
    /// The continuous states and their derivatives, (state, derivative), in the table order of
    /// the derivatives.
    states: Vec<(Vr, Vr)>,
}

fn derived<M: Model>() -> &'static Derived {
    static CACHE: OnceLock<Mutex<HashMap<TypeId, &'static Derived>>> = OnceLock::new();
    let mut cache = CACHE
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    cache.entry(TypeId::of::<M>()).or_insert_with(|| {
        let guid = crate::xml::guid_me(&M::INFO, M::MODEL_EXCHANGE.as_ref());
        let start_state_bytes =
            crate::fmu_state::start_state_bytes(&Instance::<M, NoSink>::fresh_snapshot(), &guid);
        Box::leak(Box::new(Derived {
            guid,
            start_state_bytes,
            table: crate::variables::check_table(M::INFO.variables),
            flags: flags::table(M::INFO.variables),
            bounded_outputs: M::INFO
                .variables
                .iter()
                .filter(|v| {
                    v.causality == Causality::Output
                        && v.ty == VarType::Real
                        && (v.min.is_some() || v.max.is_some())
                })
                .collect(),
            states: M::INFO
                .variables
                .iter()
                .filter_map(|v| v.derivative.map(|s| (s, v.vr)))
                .collect(),
        }))
    })
}

/// The Real outputs of a model with a declared range, which [`outputs_in_range`] checks
/// (computed once per process).
pub fn bounded_outputs_of<M: Model>() -> &'static [&'static crate::Variable] {
    &derived::<M>().bounded_outputs
}

/// The continuous states of a model and their derivatives (computed once per process).
pub fn states_of<M: Model>() -> &'static [(Vr, Vr)] {
    &derived::<M>().states
}

/// A sink for the instance type of [`Instance::fresh_snapshot`] outside an instance.
struct NoSink;

impl LogSink for NoSink {
    fn log(&self, _: Status, _: &str, _: &str) {}
}

/// The serialized start state's size of a model, every number counted at its longest
/// (computed once per process).
pub fn start_state_bytes<M: Model>() -> usize {
    derived::<M>().start_state_bytes
}

/// The GUID of a model's modelDescription.xml (computed once per process).
pub fn guid_of<M: Model>() -> &'static str {
    &derived::<M>().guid
}

impl<M: Model, L: LogSink> Instance<M, L> {
    /// fmi2Instantiate as fmi2CoSimulation, after the C layer has checked the pointers.
    pub fn new(
        instance_name: &str,
        guid: &str,
        sink: L,
        logging_on: bool,
    ) -> std::result::Result<Self, (L, String)> {
        Self::new_for(
            Interface::CoSimulation,
            instance_name,
            guid,
            sink,
            logging_on,
        )
    }

    /// fmi2Instantiate for `interface`; Model Exchange only for a model that declares it
    /// ([`Model::MODEL_EXCHANGE`]).
    pub fn new_for(
        interface: Interface,
        instance_name: &str,
        guid: &str,
        sink: L,
        logging_on: bool,
    ) -> std::result::Result<Self, (L, String)> {
        if interface == Interface::ModelExchange && M::MODEL_EXCHANGE.is_none() {
            return Err((
                sink,
                "fmi2Instantiate: fmuType fmi2ModelExchange (0) requested, this FMU supports only \
                 fmi2CoSimulation (1) (its modelDescription.xml has no <ModelExchange>)"
                    .to_string(),
            ));
        }
        let derived = derived::<M>();
        let expected = derived.guid.as_str();
        if guid != expected {
            return Err((
                sink,
                format!(
                    "fmi2Instantiate: GUID '{guid}' does not match this FMU's GUID '{expected}' \
                     (the modelDescription.xml and the binary come from different builds)"
                ),
            ));
        }
        if let Err(e) = &derived.table {
            return Err((
                sink,
                format!("fmi2Instantiate: invalid variable table: {e}"),
            ));
        }
        let categories: Vec<&'static str> = STANDARD_LOG_CATEGORIES
            .iter()
            .chain(M::INFO.extra_log_categories.iter())
            .map(|(n, _)| *n)
            .collect();
        let enabled = vec![logging_on; categories.len()];
        let (calls, problem) = CallLog::from_environment();
        if let Some(problem) = problem {
            // Said once, at instantiation: a run that asked for a call log and has none.
            sink.log_or_stderr(
                Status::Warning,
                "logStatusWarning",
                &format!("[{}] fmi2Instantiate: {problem}", M::INFO.model_identifier),
            );
        }
        Ok(Instance {
            instance_name: instance_name.to_string(),
            guid: guid.to_string(),
            sink,
            logging_on,
            enabled,
            log_events: logging_on,
            calls,
            refusal: None,
            categories,
            flags: &derived.flags,
            bounded_outputs: &derived.bounded_outputs,
            states: &derived.states,
            dirty: true,
            outputs_after_set: false,
            after_set_warned: false,
            out_of_range_warned: false,
            snapshot: Snapshot {
                interface,
                ..Self::fresh_snapshot()
            },
            interface,
            me_stale: true,
        })
    }

    /// The interface this instance was instantiated for.
    pub fn interface(&self) -> Interface {
        self.interface
    }

    fn fresh_snapshot() -> Snapshot<M> {
        let vars = M::INFO.variables;
        let values = Values::from_start(vars);
        let inputs = vars
            .iter()
            .map(|v| InputPolynomial {
                value: values.real[v.vr as usize],
                ..Default::default()
            })
            .collect();
        Snapshot {
            state: State::Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            terminated: false,
            set_since_step: false,
            after_set: false,
            model: M::new(&values),
            values,
            inputs,
            interface: Interface::CoSimulation,
            me: Default::default(),
        }
    }

    pub fn state(&self) -> State {
        self.snapshot.state
    }

    pub fn time(&self) -> f64 {
        self.snapshot.time
    }

    pub fn values(&self) -> &Values {
        &self.snapshot.values
    }

    pub fn model(&self) -> &M {
        &self.snapshot.model
    }

    pub fn sink(&self) -> &L {
        &self.sink
    }

    /// Refuse the call: log the reason and apply the state machine's consequence. After
    /// fmi2Error "the simulation cannot be continued with this FMU instance" (FMI 2.0 §2.1.3):
    /// the instance enters the Error state, where only fmi2SetFMUstate, fmi2Reset,
    /// fmi2FreeInstance, the getters and the FMU-state functions remain; after fmi2Fatal,
    /// nothing. fmi2Discard changes no state here (a discarded step moves to StepFailed in
    /// [`Instance::do_step`]).
    pub fn refuse(&mut self, kind: Refused, message: impl AsRef<str>) -> Refused {
        self.log_status(kind.status(), message.as_ref());
        if self.logs_call(kind.status()) {
            // The call log names the reason of a refused call next to the call.
            self.refusal = Some(message.as_ref().to_string());
        }
        match kind {
            Refused::Error if self.snapshot.state != Fatal => self.snapshot.state = Error,
            Refused::Fatal => self.snapshot.state = Fatal,
            _ => {}
        }
        kind
    }

    /// [`Instance::refuse`] with fmi2Error.
    pub fn error(&mut self, message: impl AsRef<str>) -> Refused {
        self.refuse(Refused::Error, message)
    }

    /// Log a warning (the call goes on and returns fmi2OK or fmi2Warning as the caller says).
    pub fn warn(&self, message: impl AsRef<str>) {
        self.log_status(Status::Warning, message.as_ref());
    }

    /// After a panic inside a call the instance is in an unknown condition: the Error state
    /// (only reset, restore or free make sense), with the panic's message logged.
    pub fn poison(&mut self, what: &str) {
        self.error(format!("internal error (panic): {what}"));
    }

    /// The state-machine check at the top of every call.
    pub fn check(&mut self, call: Call) -> CallResult {
        self.check_named(call, call.name())
    }

    /// The state-machine check, naming the exact function (`fmi2GetReal`, not `fmi2GetXXX`).
    pub fn check_named(&mut self, call: Call, name: &str) -> CallResult {
        if call.allowed_for(self.interface, self.snapshot.state) {
            Ok(())
        } else if !call.belongs_to(self.interface) {
            let interface = self.interface.name();
            Err(self.error(format!(
                "{name} is not a function of FMI 2.0 {interface}, the interface this instance was instantiated for"
            )))
        } else {
            let state = self.snapshot.state;
            let interface = self.interface.name();
            Err(self.error(format!(
                "{name} is not allowed in state {state:?} (FMI 2.0 {interface} state machine)"
            )))
        }
    }

    pub fn setup_experiment(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> CallResult {
        self.check(Call::SetupExperiment)?;
        if !start_time.is_finite() {
            return Err(self.error(format!(
                "fmi2SetupExperiment: startTime {start_time:e} is not finite"
            )));
        }
        if let Some(stop) = stop_time {
            if !(stop.is_finite() && stop >= start_time) {
                return Err(self.error(
                    format!("fmi2SetupExperiment: stopTime {stop:e} is not a finite time at or after startTime {start_time:e}"),
                ));
            }
        }
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(self.error(format!(
                    "fmi2SetupExperiment: tolerance {tol:e} is not positive"
                )));
            }
        }
        self.snapshot.start_time = start_time;
        self.snapshot.time = start_time;
        self.snapshot.stop_time = stop_time;
        for p in &mut self.snapshot.inputs {
            p.t0 = start_time;
        }
        Ok(())
    }

    pub fn enter_initialization_mode(&mut self) -> CallResult {
        self.check(Call::EnterInitializationMode)?;
        self.snapshot.state = InitializationMode;
        self.dirty = true;
        Ok(())
    }

    /// Recompute the initial values in Initialization Mode if a set made them stale, and in
    /// Event and Continuous-Time Mode the values of the current time, states and inputs;
    /// `call` is the function that needs them (named in the error).
    pub(crate) fn refresh(&mut self, call: &str) -> CallResult {
        if self.me_stale && matches!(self.snapshot.state, EventMode | ContinuousTimeMode) {
            return self.me_refresh(call);
        }
        if self.dirty && self.snapshot.state == InitializationMode {
            let s = &mut self.snapshot;
            if let Err(e) = s.model.initialize(&mut s.values, s.start_time) {
                return Err(self.error(format!("{call}: initialization failed: {e}")));
            }
            if let Err(e) =
                outputs_in_range(self.bounded_outputs.iter().copied(), &self.snapshot.values)
            {
                return Err(self.error(format!("{call}: initialization failed: {e}")));
            }
            self.dirty = false;
        }
        Ok(())
    }

    pub fn exit_initialization_mode(&mut self) -> CallResult {
        self.check(Call::ExitInitializationMode)?;
        self.dirty = true;
        if let Err(st) = self.refresh("fmi2ExitInitializationMode") {
            self.snapshot.state = Error;
            return Err(st);
        }
        self.snapshot.state = match self.interface {
            Interface::CoSimulation => StepComplete,
            // Model Exchange: Event Mode at the start time (FMI 2.0.5 §3.2.3).
            Interface::ModelExchange => EventMode,
        };
        if self.interface == Interface::ModelExchange {
            self.snapshot.me = crate::me::MeSnapshot {
                committed_time: self.snapshot.time,
                ..Default::default()
            };
        }
        self.me_stale = true;
        self.snapshot.set_since_step = false;
        self.snapshot.after_set = false;
        self.outputs_after_set = false;
        Ok(())
    }

    pub fn terminate(&mut self) -> CallResult {
        self.check(Call::Terminate)?;
        self.snapshot.state = Terminated;
        Ok(())
    }

    pub fn reset(&mut self) -> CallResult {
        self.check(Call::Reset)?;
        self.snapshot = Snapshot {
            interface: self.interface,
            ..Self::fresh_snapshot()
        };
        self.dirty = true;
        self.me_stale = true;
        self.outputs_after_set = false;
        self.out_of_range_warned = false;
        Ok(())
    }

    fn lookup(
        &mut self,
        call: &str,
        vr: Vr,
        ty: VarType,
    ) -> CallResult<&'static crate::variables::Variable> {
        if self
            .flags
            .get(vr as usize)
            .is_some_and(|&f| f & flags::TYPE == flags::type_code(ty))
        {
            return Ok(&M::INFO.variables[vr as usize]);
        }
        match M::INFO.variable(vr) {
            Some(v) if v.ty == ty => Ok(v),
            Some(v) => Err(self.error(format!(
                "{call}: value reference {vr} is '{}', a {} variable, not {}",
                v.name,
                v.ty.xml_name(),
                ty.xml_name()
            ))),
            None => Err(self.error(format!(
                "{call}: unknown value reference {vr} (this FMU has {} variables)",
                M::INFO.variables.len()
            ))),
        }
    }

    fn check_get(&mut self, call: &str) -> CallResult {
        self.check_named(Call::Get, call)?;
        self.after_set(call)?;
        self.refresh(call)
    }

    /// A get after a set at a communication point (FMI 2.0 §4.2.1 forbids it to the master;
    /// some engines do it, e.g. Ecos after every transfer): harmless, so answered with outputs
    /// recomputed from the inputs as set ([`Model::outputs_after_set`]) and fmi2OK, with one
    /// warning per instance.
    fn after_set(&mut self, call: &str) -> CallResult {
        if !(self.snapshot.set_since_step && self.snapshot.state == StepComplete) {
            return Ok(());
        }
        if !self.after_set_warned {
            self.after_set_warned = true;
            self.warn(format!(
                "{call} after fmi2SetXXX without fmi2DoStep in between (FMI 2.0 §4.2.1 does not allow the master \
                 this): answered with the outputs recomputed from the inputs as set; said once per instance"
            ));
        }
        if !self.outputs_after_set {
            let s = &mut self.snapshot;
            if let Err(e) = s.model.outputs_after_set(&mut s.values) {
                s.after_set = false;
                return Err(self.error(format!("{call} after fmi2SetXXX: {e}")));
            }
            s.after_set = true;
            self.outputs_after_set = true;
        }
        Ok(())
    }

    fn check_set(
        &mut self,
        call: &str,
        vr: Vr,
        ty: VarType,
    ) -> CallResult<&'static crate::variables::Variable> {
        let v = self.lookup(call, vr, ty)?;
        let f = self.flags[vr as usize];
        let ok = match self.snapshot.state {
            StepComplete | EventMode => f & flags::STEP_MODE != 0,
            // Continuous inputs and continuous states (FMI 2.0.5 §3.2.3, footnote 5).
            ContinuousTimeMode => f & flags::CONTINUOUS_TIME != 0,
            _ => f & flags::BEFORE_INIT != 0,
        };
        if !ok {
            return Err(self.error(format!(
                "{call}: variable '{}' ({}, {}) cannot be set in state {:?}",
                v.name,
                v.causality.xml_name(),
                v.variability.xml_name(),
                self.snapshot.state
            )));
        }
        Ok(v)
    }

    /// A setter changed `n` values: outputs are stale until the next step (or, in
    /// Initialization Mode, the next refresh).
    fn mark_set(&mut self, n: usize) {
        if n == 0 {
            return;
        }
        self.dirty = true;
        self.me_stale = true;
        self.outputs_after_set = false;
        if self.snapshot.state == EventMode {
            // A value set at an event takes effect through the event iteration: fmi2NewDiscreteStates
            // must follow before Continuous-Time Mode.
            self.snapshot.me.discrete_done = false;
        }
        if self.snapshot.state == StepComplete {
            self.snapshot.set_since_step = true;
            if self.snapshot.after_set {
                // Once a get followed a set at this communication point, the outputs follow
                // every further set at once, so that the values always match the inputs (an
                // FMU state saved now is consistent). A failure is reported at the next get.
                let s = &mut self.snapshot;
                s.after_set = s.model.outputs_after_set(&mut s.values).is_ok();
                self.outputs_after_set = s.after_set;
            }
        }
    }

    pub fn get_real(&mut self, vrs: &[Vr], out: &mut [f64]) -> CallResult {
        self.check_get("fmi2GetReal")?;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            self.lookup("fmi2GetReal", vr, VarType::Real)?;
            *o = self.snapshot.values.real[vr as usize];
        }
        Ok(())
    }

    pub fn get_integer(&mut self, vrs: &[Vr], out: &mut [i32]) -> CallResult {
        self.check_get("fmi2GetInteger")?;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            self.lookup("fmi2GetInteger", vr, VarType::Integer)?;
            *o = self.snapshot.values.integer[vr as usize];
        }
        Ok(())
    }

    /// Boolean values as `bool` or as the C ABI's fmi2Boolean (written in place).
    pub fn get_boolean<B: AsBool>(&mut self, vrs: &[Vr], out: &mut [B]) -> CallResult {
        self.check_get("fmi2GetBoolean")?;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            self.lookup("fmi2GetBoolean", vr, VarType::Boolean)?;
            *o = B::from_bool(self.snapshot.values.boolean[vr as usize]);
        }
        Ok(())
    }

    /// String values by value reference (the C layer keeps the returned strings alive).
    pub fn get_string(&mut self, vrs: &[Vr]) -> CallResult<Vec<String>> {
        self.check_get("fmi2GetString")?;
        let mut out = Vec::with_capacity(vrs.len());
        for &vr in vrs {
            self.lookup("fmi2GetString", vr, VarType::String)?;
            out.push(self.snapshot.values.string[vr as usize].clone());
        }
        Ok(out)
    }

    pub fn set_real(&mut self, vrs: &[Vr], vals: &[f64]) -> CallResult {
        // The state first (a setter of any length is refused where setters are not allowed),
        // then every value, so that a rejected call changes nothing.
        self.check_named(Call::SetReal, "fmi2SetReal")?;
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = self.check_set("fmi2SetReal", vr, VarType::Real)?;
            if !x.is_finite() {
                return Err(self.error(format!(
                    "fmi2SetReal: value {x} for '{}' is not finite",
                    v.name
                )));
            }
            if self.flags[vr as usize] & flags::BOUNDED != 0
                && (v.min.is_some_and(|m| x < m) || v.max.is_some_and(|m| x > m))
            {
                return Err(self.error(format!(
                    "fmi2SetReal: value {} for '{}' is outside [{}, {}] [{}]",
                    crate::Num(x),
                    v.name,
                    crate::Num(v.min.unwrap_or(f64::NEG_INFINITY)),
                    crate::Num(v.max.unwrap_or(f64::INFINITY)),
                    v.unit.unwrap_or("1")
                )));
            }
        }
        if self.snapshot.state == ContinuousTimeMode {
            // A continuous state set by its variable: the state vector with this value.
            self.set_states_by_variable(vrs, vals);
        }
        let t = self.snapshot.time;
        for (&vr, &x) in vrs.iter().zip(vals) {
            self.snapshot.values.real[vr as usize] = x;
            // A new value without derivatives means derivatives zero from now on.
            self.snapshot.inputs[vr as usize] = InputPolynomial {
                value: x,
                t0: t,
                d1: 0.0,
                d2: 0.0,
            };
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn set_integer(&mut self, vrs: &[Vr], vals: &[i32]) -> CallResult {
        self.check_named(Call::Set, "fmi2SetInteger")?;
        for (&vr, &x) in vrs.iter().zip(vals) {
            let v = self.check_set("fmi2SetInteger", vr, VarType::Integer)?;
            let x = x as f64;
            if self.flags[vr as usize] & flags::BOUNDED != 0
                && (v.min.is_some_and(|m| x < m) || v.max.is_some_and(|m| x > m))
            {
                return Err(self.error(format!(
                    "fmi2SetInteger: value {x} for '{}' is outside [{}, {}]",
                    v.name,
                    v.min.unwrap_or(f64::NEG_INFINITY),
                    v.max.unwrap_or(f64::INFINITY)
                )));
            }
        }
        for (&vr, &x) in vrs.iter().zip(vals) {
            self.snapshot.values.integer[vr as usize] = x;
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    /// Boolean values as `bool` or as the C ABI's fmi2Boolean (no copy of the caller's array).
    pub fn set_boolean<B: Copy + AsBool>(&mut self, vrs: &[Vr], vals: &[B]) -> CallResult {
        self.check_named(Call::Set, "fmi2SetBoolean")?;
        for &vr in vrs {
            self.check_set("fmi2SetBoolean", vr, VarType::Boolean)?;
        }
        for (&vr, &x) in vrs.iter().zip(vals) {
            self.snapshot.values.boolean[vr as usize] = x.as_bool();
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn set_string(&mut self, vrs: &[Vr], vals: &[String]) -> CallResult {
        self.check_named(Call::Set, "fmi2SetString")?;
        for &vr in vrs {
            self.check_set("fmi2SetString", vr, VarType::String)?;
        }
        for (&vr, x) in vrs.iter().zip(vals) {
            self.snapshot.values.string[vr as usize] = x.clone();
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn set_real_input_derivatives(
        &mut self,
        vrs: &[Vr],
        orders: &[i32],
        vals: &[f64],
    ) -> CallResult {
        const CALL: &str = "fmi2SetRealInputDerivatives";
        self.check(Call::SetRealInputDerivatives)?;
        if !M::INFO.capabilities.can_interpolate_inputs {
            return Err(self.error(format!(
                "{CALL}: this FMU declares canInterpolateInputs=\"false\""
            )));
        }
        for ((&vr, &order), &x) in vrs.iter().zip(orders).zip(vals) {
            let v = self.lookup(CALL, vr, VarType::Real)?;
            if v.causality != Causality::Input
                || v.variability != crate::variables::Variability::Continuous
            {
                return Err(self.error(format!(
                    "{CALL}: '{}' is not a continuous Real input",
                    v.name
                )));
            }
            if !(1..=2).contains(&order) {
                return Err(self.error(format!(
                    "{CALL}: order {order} for '{}' is not 1 or 2",
                    v.name
                )));
            }
            if !x.is_finite() {
                return Err(self.error(format!(
                    "{CALL}: derivative {x} of order {order} for '{}' is not finite",
                    v.name
                )));
            }
        }
        let t = self.snapshot.time;
        for ((&vr, &order), &x) in vrs.iter().zip(orders).zip(vals) {
            self.snapshot.inputs[vr as usize].set_derivative(t, order, x);
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn get_real_output_derivatives(
        &mut self,
        vrs: &[Vr],
        orders: &[i32],
        out: &mut [f64],
    ) -> CallResult {
        const CALL: &str = "fmi2GetRealOutputDerivatives";
        self.check(Call::GetRealOutputDerivatives)?;
        self.after_set(CALL)?;
        let max = M::INFO.capabilities.max_output_derivative_order as i32;
        for ((&vr, &order), o) in vrs.iter().zip(orders).zip(out.iter_mut()) {
            let v = self.lookup(CALL, vr, VarType::Real)?;
            if v.causality != Causality::Output {
                return Err(self.error(format!("{CALL}: '{}' is not an output", v.name)));
            }
            if order < 1 || order > max {
                return Err(self.error(
                    format!("{CALL}: order {order} for '{}' is outside 1..={max} (maxOutputDerivativeOrder)", v.name),
                ));
            }
            match self
                .snapshot
                .model
                .output_derivative(&self.snapshot.values, vr, order as u32)
            {
                Ok(d) if d.is_finite() => *o = d,
                Ok(d) => {
                    return Err(self.error(format!("{CALL}: derivative of '{}' is {d}", v.name)))
                }
                Err(e) => return Err(self.error(format!("{CALL}: '{}': {e}", v.name))),
            }
        }
        Ok(())
    }

    pub fn do_step(&mut self, tc: f64, h: f64) -> CallResult {
        const CALL: &str = "fmi2DoStep";
        self.check(Call::DoStep)?;
        let s = &self.snapshot;
        let tol = TIME_TOLERANCE * s.time.abs().max(1.0);
        if !(h > 0.0 && h.is_finite()) {
            return Err(self.error(format!(
                "{CALL}: communicationStepSize {h:e} must be positive and finite"
            )));
        }
        if !tc.is_finite() || (tc - s.time).abs() > tol {
            return Err(self.error(
                format!(
                    "{CALL}: currentCommunicationPoint {:e} does not continue the last step, which ended at {:e} \
                     (use fmi2SetFMUstate to go back in time)",
                    tc,
                    s.time
                ),
            ));
        }
        if let Some(stop) = s.stop_time {
            if tc + h > stop + tol {
                return Err(self.error(format!(
                    "{CALL}: step to {:e} goes past stopTime {stop:e}",
                    tc + h
                )));
            }
        }
        let events = Events {
            sink: &self.sink,
            enabled: self.log_events,
            model: M::INFO.model_identifier,
        };
        let s = &mut self.snapshot;
        // Model::do_step leaves the model and the values untouched when it fails.
        // The model runs on the FMU's own clock, which the check above keeps within rounding of
        // the master's: inputs set at this communication point are then exactly at offset 0 of
        // their polynomials, and the same inputs give the same step at any absolute time.
        let t = s.time;
        match s.model.do_step(&mut s.values, &s.inputs, t, h, &events) {
            Ok(()) => {
                s.time = t + h;
                s.set_since_step = false;
                s.after_set = false;
                self.outputs_after_set = false;
                // An output beyond its declared range after a step is warned about (once until
                // it is back within), the step stands: the loop is leaving what the FMU is made
                // for (at initialization the same is refused: nothing has run yet).
                match outputs_in_range(self.bounded_outputs.iter().copied(), &self.snapshot.values)
                {
                    Ok(()) => self.out_of_range_warned = false,
                    Err(e) if !self.out_of_range_warned => {
                        self.out_of_range_warned = true;
                        self.warn(format!(
                            "{CALL} at t = {}: {e}; said once until it is back within its range",
                            crate::Num(tc)
                        ));
                    }
                    Err(_) => {}
                }
                Ok(())
            }
            Err(err) => match err {
                StepError::Discard(msg) => {
                    s.state = StepFailed;
                    s.terminated = true;
                    Err(self.refuse(Refused::Discard, format!("{CALL} at t = {}: {msg}; the simulation cannot continue (fmi2Terminated = true)", crate::Num(tc))))
                }
                StepError::Error(msg) => {
                    s.state = Error;
                    Err(self.error(format!("{CALL} at t = {}: {msg}", crate::Num(tc))))
                }
            },
        }
    }

    pub fn terminated(&self) -> bool {
        self.snapshot.terminated
    }

    /// fmi2GetDirectionalDerivative and the asynchronous-step functions are not provided.
    pub fn unsupported(&mut self, call: Call, what: &str) -> Refused {
        if let Err(r) = self.check(call) {
            return r;
        }
        self.error(format!("{}: {what}", call.name()))
    }
}

/// Every Real output with a declared range within it (the range is documented in the variable's
/// description and the modelDescription.xml): initialization that gives a value outside is
/// refused with fmi2Error naming the output, a step that does is warned about. `Err` names the
/// first output outside.
pub fn outputs_in_range<'a>(
    vars: impl IntoIterator<Item = &'a crate::Variable>,
    values: &Values,
) -> Result<(), String> {
    for v in vars {
        if v.causality != Causality::Output || v.ty != VarType::Real {
            continue;
        }
        if v.min.is_none() && v.max.is_none() {
            continue;
        }
        let x = values.real[v.vr as usize];
        let (lo, hi) = (
            v.min.unwrap_or(f64::NEG_INFINITY),
            v.max.unwrap_or(f64::INFINITY),
        );
        if !(lo..=hi).contains(&x) {
            return Err(format!(
                "the output '{}' = {} {} is outside its declared range [{}, {}]: not passed on",
                v.name,
                crate::Num(x),
                v.unit.unwrap_or(""),
                crate::Num(lo),
                crate::Num(hi)
            ));
        }
    }
    Ok(())
}

/// A Boolean as Rust's `bool` or as the C ABI's fmi2Boolean (an int, nonzero = true). Both are
/// `Copy` scalars, taken by value.
#[allow(clippy::wrong_self_convention)]
pub trait AsBool {
    fn as_bool(self) -> bool;
    fn from_bool(b: bool) -> Self;
}

impl AsBool for bool {
    fn as_bool(self) -> bool {
        self
    }
    fn from_bool(b: bool) -> Self {
        b
    }
}

impl AsBool for i32 {
    fn as_bool(self) -> bool {
        self != 0
    }
    fn from_bool(b: bool) -> Self {
        b as i32
    }
}

/// The per-value-reference bits of [`Instance::flags`].
mod flags {
    use crate::variables::{Causality, VarType, Variability, Variable};

    pub const TYPE: u8 = 0b11;
    pub const BEFORE_INIT: u8 = 1 << 2;
    pub const STEP_MODE: u8 = 1 << 3;
    pub const BOUNDED: u8 = 1 << 4;
    /// Settable in Continuous-Time Mode: a continuous input or a continuous state.
    pub const CONTINUOUS_TIME: u8 = 1 << 5;

    #[inline]
    pub fn type_code(ty: VarType) -> u8 {
        match ty {
            VarType::Real => 0,
            VarType::Integer => 1,
            VarType::Boolean => 2,
            VarType::String => 3,
        }
    }

    pub fn table(vars: &[Variable]) -> Vec<u8> {
        vars.iter()
            .map(|v| {
                type_code(v.ty)
                    | if v.settable_before_init() {
                        BEFORE_INIT
                    } else {
                        0
                    }
                    | if v.settable_in_step_mode() {
                        STEP_MODE
                    } else {
                        0
                    }
                    | if v.min.is_some() || v.max.is_some() {
                        BOUNDED
                    } else {
                        0
                    }
                    | if (v.causality == Causality::Input
                        && v.variability == Variability::Continuous)
                        || vars.iter().any(|w| w.derivative == Some(v.vr))
                    {
                        CONTINUOUS_TIME
                    } else {
                        0
                    }
            })
            .collect()
    }
}
