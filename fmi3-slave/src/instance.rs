//! One FMI 3.0 Co-Simulation instance over any [`fmi2_slave::Model`], in safe Rust: the value
//! store, the clocks, the model and the state machine of [`crate::state`]. Every rule lives
//! here, so that a C layer over it only converts arguments.
//!
//! The states: Instantiated, Initialization Mode, Event Mode (with `eventModeUsed`), Step Mode
//! and Terminated. Every illegal call or argument returns fmi3Error
//! (`2_2_common_mechanisms.adoc:225`) and moves the instance to Terminated
//! (`2_3_common_states.adoc:24`), with a reason that names the FMU, the call and the
//! variable, logged only as the logging settings allow (`2_3:82`, `2_2:223`). Citations are
//! `file.adoc:line` of the standard at tag v3.0.2.

use fmi2_slave::clock::check_clocks;
use fmi2_slave::instance::{bounded_outputs_of, outputs_in_range};
use fmi2_slave::model::{EventInfo, EventLog, InputPolynomial, Model, StepError, Values};
use fmi2_slave::variables::{check_table, Causality, Initial, VarType, Variability, Variable, Vr};
use fmi2_slave::{Clock, Num};

use fmi2_slave::me::MeSnapshot;

use crate::state::{Call, CallResult, Interface, Refused, State, Status};
use State::*;

/// Tolerance for "the communication point continues the last step" (relative to time), as in
/// `fmi2-slave`.
const TIME_TOLERANCE: f64 = 1e-9;

/// Where messages go: the C logger callback in an FMU, a vector in tests. The instance calls it
/// only for enabled categories.
pub trait LogSink {
    fn log(&self, status: Status, category: &str, message: &str);
}

/// The log categories of every FMU of this layer, (name, description).
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    (
        "logEvents",
        "Cycle resets and other events, with their time",
    ),
    ("logStatusWarning", "Calls that returned fmi3Warning"),
    (
        "logStatusDiscard",
        "Calls that returned fmi3Discard: the physics left its valid domain",
    ),
    (
        "logStatusError",
        "Calls that returned fmi3Error: illegal calls and bad arguments, with the reason",
    ),
    ("logStatusFatal", "Calls that returned fmi3Fatal"),
    ("logAll", "Every message"),
];

/// The instantiation token of a model: the digest of its FMI 3.0 modelDescription.xml
/// ([`crate::xml::instantiation_token`]), computed once per model type and process.
pub fn instantiation_token<M: Model>() -> &'static str {
    use std::any::TypeId;
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<HashMap<TypeId, &'static str>>> = OnceLock::new();
    let mut cache = CACHE
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    cache.entry(TypeId::of::<M>()).or_insert_with(|| {
        Box::leak(
            crate::xml::instantiation_token(&M::INFO, M::CLOCKS, M::MODEL_EXCHANGE.as_ref())
                .into_boxed_str(),
        )
    })
}

/// The name of the independent variable, which FMI 3.0 requires ("Exactly one variable of an
/// FMU must be defined as independent", `2_4_common_schema.adoc:974`) and the table does not
/// have: the layer adds it after the clocks.
pub const TIME_NAME: &str = "time";

/// The value reference of the independent variable `time`: after the variables and clocks.
pub fn time_vr<M: Model>() -> Vr {
    (M::INFO.variables.len() + M::CLOCKS.len()) as Vr
}

/// The number of event indicators of a model that offers Model Exchange (0 otherwise).
pub fn event_indicator_count<M: Model>() -> usize {
    fmi2_slave::me::ni::<M>()
}

/// The value reference of event indicator `k`: FMI 3.0 declares each event indicator as a
/// variable (`<EventIndicator valueReference=…>`, `2_4_common_schema.adoc`), which the table
/// does not have, so the layer adds them after `time`, as `time` is added after the clocks.
pub fn event_indicator_vr<M: Model>(k: usize) -> Vr {
    time_vr::<M>() + 1 + k as Vr
}

/// The name of event indicator `k` ([`event_indicator_vr`]).
pub fn event_indicator_name(k: usize) -> String {
    format!("event_indicator_{k}")
}

/// The event indicator a value reference names, if any.
pub fn event_indicator_of<M: Model>(vr: Vr) -> Option<usize> {
    let first = time_vr::<M>() as usize + 1;
    (vr as usize)
        .checked_sub(first)
        .filter(|&k| k < event_indicator_count::<M>())
}

/// What fmi3DoStep returns besides its status.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    pub event_handling_needed: bool,
    pub terminate_simulation: bool,
    pub early_return: bool,
    pub last_successful_time: f64,
}

/// What fmi3UpdateDiscreteStates returns besides its status.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct DiscreteStates {
    pub discrete_states_need_update: bool,
    pub terminate_simulation: bool,
    /// Only valid in Model Exchange (`2_3:641`, `:648`): false in Co-Simulation.
    pub nominals_of_continuous_states_changed: bool,
    pub values_of_continuous_states_changed: bool,
    /// `nextEventTimeDefined` and `nextEventTime`.
    pub next_event_time: Option<f64>,
}

pub struct Instance<M: Model, L: LogSink> {
    pub instance_name: String,
    pub(crate) sink: L,
    /// The interface it was instantiated for.
    pub(crate) interface: Interface,
    /// Model Exchange: the continuous states and their derivatives, (state, derivative) by
    /// value reference ([`fmi2_slave::me::states_of`]; empty in Co-Simulation).
    pub(crate) states: &'static [(Vr, Vr)],
    /// The Real outputs with a declared range, checked after every step and evaluation
    /// ([`fmi2_slave::instance::bounded_outputs_of`]).
    pub(crate) bounded_outputs: &'static [&'static fmi2_slave::Variable],
    /// Model Exchange: the time line and the event iteration ([`crate::me`]).
    pub(crate) me: MeSnapshot,
    /// Model Exchange: a set, a new time or new states made the values stale; the next get in
    /// Event or Continuous-Time Mode recomputes them ([`Model::me_values`]).
    pub(crate) me_stale: bool,
    /// The categories, and whether each is enabled.
    pub(crate) categories: Vec<&'static str>,
    pub(crate) enabled: Vec<bool>,
    pub(crate) event_mode_used: bool,
    pub(crate) state: State,
    pub(crate) time: f64,
    pub(crate) start_time: f64,
    pub(crate) stop_time: Option<f64>,
    pub(crate) values: Values,
    /// Float64 inputs as constant polynomials (FMI 3.0 has no input derivatives), indexed by
    /// value reference, for [`Model::do_step`].
    pub(crate) inputs: Vec<InputPolynomial>,
    pub(crate) model: M,
    /// The activation of each clock of [`Model::CLOCKS`], in list order.
    pub(crate) clocks: Vec<bool>,
    /// Co-Simulation: the output clocks the last fmi3DoStep ticked were handled (deactivated
    /// by fmi3UpdateDiscreteStates); false again after the next step.
    pub(crate) ticks_handled: bool,
    /// Initialization Mode: a set made the initial values stale.
    pub(crate) dirty: bool,
    /// Step Mode: a variable was set since the last fmi3DoStep (a get is then not allowed,
    /// `4_2:66`).
    pub(crate) set_since_step: bool,
    /// Event Mode: the model as it was at the start of this super-dense time instant (at
    /// fmi3EnterEventMode, fmi3ExitInitializationMode or the last fmi3UpdateDiscreteStates);
    /// every evaluation of the event starts from it.
    pub(crate) event_base: Option<M>,
    /// Event Mode: an input or a clock changed since the event was last evaluated.
    pub(crate) event_pending: bool,
    /// Event Mode: fmi3UpdateDiscreteStates has not been called since the instant began or
    /// since a clock was set (it "must be called at least once per super-dense time
    /// instant", `2_3:625`).
    pub(crate) update_needed: bool,
    /// What the last evaluation of the event reported.
    pub(crate) event_info: EventInfo,
    /// The warning about an output beyond its declared range was given (and the output has not
    /// been back within since).
    pub(crate) out_of_range_warned: bool,
}

/// The model's event messages through the instance's enabled categories.
pub(crate) struct Events<'a, L: LogSink> {
    pub(crate) sink: &'a L,
    pub(crate) events: bool,
    pub(crate) warnings: bool,
    pub(crate) model: &'static str,
    pub(crate) call: &'static str,
}

impl<L: LogSink> EventLog for Events<'_, L> {
    fn events_enabled(&self) -> bool {
        self.events
    }
    fn event(&self, message: &str) {
        if self.events {
            self.sink.log(Status::Ok, "logEvents", message);
        }
    }
    fn warning(&self, message: &str) {
        if self.warnings {
            self.sink.log(
                Status::Warning,
                "logStatusWarning",
                &format!("[{}] {}: {message}", self.model, self.call),
            );
        }
    }
}

/// The FMI 3.0 name of a variable type of the table.
fn type_name(ty: VarType) -> &'static str {
    match ty {
        VarType::Real => "Float64",
        VarType::Integer => "Int32",
        VarType::Boolean => "Boolean",
        VarType::String => "String",
    }
}

fn category_of(status: Status) -> &'static str {
    match status {
        Status::Ok => "logEvents",
        Status::Warning => "logStatusWarning",
        Status::Discard => "logStatusDiscard",
        Status::Error => "logStatusError",
        Status::Fatal => "logStatusFatal",
    }
}

/// The categories of a model: the layer's and the model's own.
fn categories_of<M: Model>() -> Vec<&'static str> {
    LOG_CATEGORIES
        .iter()
        .chain(M::INFO.extra_log_categories.iter())
        .map(|(n, _)| *n)
        .collect()
}

impl<M: Model, L: LogSink> Instance<M, L> {
    /// fmi3InstantiateCoSimulation, after a C layer has converted the arguments. `Err` gives the
    /// sink back with the reason, which has been logged if `logging_on`.
    pub fn new(
        instance_name: &str,
        token: &str,
        sink: L,
        logging_on: bool,
        event_mode_used: bool,
    ) -> Result<Self, (L, String)> {
        Self::new_for(
            Interface::CoSimulation,
            instance_name,
            token,
            sink,
            logging_on,
            event_mode_used,
        )
    }

    /// fmi3InstantiateModelExchange, for a model that offers it ([`Model::MODEL_EXCHANGE`]).
    /// Event Mode is part of Model Exchange, so the clocks need no `eventModeUsed`.
    pub fn new_model_exchange(
        instance_name: &str,
        token: &str,
        sink: L,
        logging_on: bool,
    ) -> Result<Self, (L, String)> {
        Self::new_for(
            Interface::ModelExchange,
            instance_name,
            token,
            sink,
            logging_on,
            true,
        )
    }

    fn new_for(
        interface: Interface,
        instance_name: &str,
        token: &str,
        sink: L,
        logging_on: bool,
        event_mode_used: bool,
    ) -> Result<Self, (L, String)> {
        let id = M::INFO.model_identifier;
        let call = match interface {
            Interface::CoSimulation => "fmi3InstantiateCoSimulation",
            Interface::ModelExchange => "fmi3InstantiateModelExchange",
        };
        let why = if interface == Interface::ModelExchange && M::MODEL_EXCHANGE.is_none() {
            Some(format!(
                "{call}: this FMU offers FMI 3.0 Co-Simulation only, not Model Exchange"
            ))
        } else if instance_name.trim().is_empty() {
            Some(format!(
                "{call}: instanceName {instance_name:?} must have a character that is not white \
                 space (2_3_common_states.adoc:60)"
            ))
        } else if token != instantiation_token::<M>() {
            Some(format!(
                "{call}: instantiationToken '{token}' is not this FMU's '{}' (the \
                 modelDescription.xml and the binary come from different builds)",
                instantiation_token::<M>()
            ))
        } else if let Err(e) =
            check_table(M::INFO.variables)
                .and_then(|()| check_clocks(M::INFO.variables, M::CLOCKS))
                .and_then(|()| {
                    let added: Vec<String> = std::iter::once(TIME_NAME.to_string())
                        .chain((0..event_indicator_count::<M>()).map(event_indicator_name))
                        .collect();
                    let taken = M::INFO
                        .variables
                        .iter()
                        .map(|v| v.name)
                        .chain(M::CLOCKS.iter().map(|c| c.name))
                        .find(|n| added.iter().any(|a| a == n));
                    match taken {
                        Some(n) => Err(format!(
                            "'{n}' is the name of a variable the FMI 3.0 layer adds (the independent variable, the \
                             event indicators)"
                        )),
                        None => Ok(()),
                    }
                })
        {
            Some(format!(
                "{call}: invalid variable table: {e}"
            ))
        } else if !event_mode_used && !M::CLOCKS.is_empty() {
            Some(format!(
                "{call}: eventModeUsed = fmi3False, but this FMU has clocks ({}), for which \
                 eventModeUsed = fmi3True is required (2_3_common_states.adoc:90)",
                M::CLOCKS.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
            ))
        } else {
            None
        };
        if let Some(why) = why {
            if logging_on {
                sink.log(Status::Error, "logStatusError", &format!("[{id}] {why}"));
            }
            return Err((sink, why));
        }
        let categories = categories_of::<M>();
        let enabled = vec![logging_on; categories.len()];
        let (values, inputs, model) = Self::fresh();
        Ok(Instance {
            instance_name: instance_name.to_string(),
            sink,
            interface,
            states: match interface {
                Interface::ModelExchange => fmi2_slave::me::states_of::<M>(),
                Interface::CoSimulation => &[],
            },
            bounded_outputs: bounded_outputs_of::<M>(),
            me: MeSnapshot::default(),
            me_stale: true,
            categories,
            enabled,
            event_mode_used,
            state: Instantiated,
            time: 0.0,
            start_time: 0.0,
            stop_time: None,
            values,
            inputs,
            model,
            clocks: vec![false; M::CLOCKS.len()],
            ticks_handled: false,
            dirty: true,
            set_since_step: false,
            event_base: None,
            event_pending: false,
            update_needed: false,
            event_info: EventInfo::default(),
            out_of_range_warned: false,
        })
    }

    fn fresh() -> (Values, Vec<InputPolynomial>, M) {
        let vars = M::INFO.variables;
        let values = Values::from_start(vars);
        let inputs = vars
            .iter()
            .map(|v| InputPolynomial {
                value: values.real[v.vr as usize],
                ..Default::default()
            })
            .collect();
        let model = M::new(&values);
        (values, inputs, model)
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn values(&self) -> &Values {
        &self.values
    }

    pub fn model(&self) -> &M {
        &self.model
    }

    pub fn sink(&self) -> &L {
        &self.sink
    }

    pub fn event_mode_used(&self) -> bool {
        self.event_mode_used
    }

    pub fn interface(&self) -> Interface {
        self.interface
    }

    /// Whether messages of `category` reach the logger.
    pub fn category_enabled(&self, category: &str) -> bool {
        self.categories
            .iter()
            .zip(&self.enabled)
            .any(|(c, &e)| e && (*c == category || *c == "logAll"))
    }

    pub(crate) fn log(&self, status: Status, message: &str) {
        let category = category_of(status);
        if self.category_enabled(category) {
            self.sink.log(
                status,
                category,
                &format!("[{}] {message}", M::INFO.model_identifier),
            );
        }
    }

    pub(crate) fn events(&self, call: &'static str) -> Events<'_, L> {
        Events {
            sink: &self.sink,
            events: self.category_enabled("logEvents"),
            warnings: self.category_enabled("logStatusWarning"),
            model: M::INFO.model_identifier,
            call,
        }
    }

    /// Refuse the call: log the reason (as the settings allow) and, for fmi3Error, enter
    /// Terminated (`2_3:24`). fmi3Discard leaves the state as it was (`2_2:210`).
    pub fn refuse(&mut self, kind: Refused, message: impl AsRef<str>) -> Refused {
        self.log(kind.status(), message.as_ref());
        if kind == Refused::Error {
            self.state = Terminated;
        }
        kind
    }

    /// [`Instance::refuse`] with fmi3Error.
    pub fn error(&mut self, message: impl AsRef<str>) -> Refused {
        self.refuse(Refused::Error, message)
    }

    pub(crate) fn warn(&self, message: &str) {
        self.log(Status::Warning, message);
    }

    /// The state-machine check, naming the exact function (`fmi3GetFloat64`, not the family).
    pub fn check_named(&mut self, call: Call, name: &str) -> CallResult {
        let interface = self.interface;
        if call.allowed_in(interface, self.state) {
            Ok(())
        } else if !call.belongs_to(interface) {
            let which = interface.name();
            Err(self.error(format!(
                "{name} is not a function of FMI 3.0 {which}, the interface this instance was instantiated for"
            )))
        } else {
            let (state, which) = (self.state.name(), interface.name());
            Err(self.error(format!(
                "{name} is not allowed in {state} (FMI 3.0 {which} state machine)"
            )))
        }
    }

    pub fn check(&mut self, call: Call) -> CallResult {
        self.check_named(call, call.name())
    }

    /// A function this FMU does not offer: the state check, then fmi3Error with `why`.
    /// A function of Co-Simulation that no state allows (fmi3ExitConfigurationMode, the
    /// variable dependencies) is refused with `why` alone.
    pub fn unsupported(&mut self, call: Call, name: &str, why: &str) -> Refused {
        let interface = self.interface;
        if call.belongs_to(interface) && call.allowed(interface) == 0 {
            return self.error(format!("{name}: {why}"));
        }
        if let Err(r) = self.check_named(call, name) {
            return r;
        }
        self.error(format!("{name}: {why}"))
    }

    /// The interval and shift functions: every clock of this layer is `triggered`, for which
    /// none applies (`2_2_common_mechanisms.adoc:608-622`). With no value reference there is
    /// nothing to do.
    pub fn clock_timing(&mut self, call: Call, name: &str, vrs: &[Vr]) -> CallResult {
        self.check_named(call, name)?;
        match vrs.first() {
            None => Ok(()),
            Some(&vr) => {
                let (_, c) = self.clock(name, vr)?;
                let clock = c.name;
                Err(self.error(format!(
                    "{name}: clock '{clock}' is triggered (intervalVariability = \"triggered\"): it has no interval or \
                     shift (2_2_common_mechanisms.adoc:608-622)"
                )))
            }
        }
    }

    /// fmi3SetDebugLogging: `categories` empty applies `on` to every category (`2_3:164`),
    /// otherwise to those named, which must be declared.
    pub fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> CallResult {
        self.check(Call::SetDebugLogging)?;
        for c in categories {
            if !self.categories.contains(c) {
                let declared = self.categories.join(", ");
                return Err(self.error(format!(
                    "fmi3SetDebugLogging: unknown log category '{c}' (declared: {declared})"
                )));
            }
        }
        for (c, e) in self.categories.iter().zip(self.enabled.iter_mut()) {
            if categories.is_empty() || categories.contains(c) {
                *e = on;
            }
        }
        Ok(())
    }

    /// fmi3EnterInitializationMode.
    pub fn enter_initialization_mode(
        &mut self,
        tolerance: Option<f64>,
        start_time: f64,
        stop_time: Option<f64>,
    ) -> CallResult {
        const CALL: &str = "fmi3EnterInitializationMode";
        self.check(Call::EnterInitializationMode)?;
        if !start_time.is_finite() {
            return Err(self.error(format!("{CALL}: startTime {start_time:e} is not finite")));
        }
        if let Some(stop) = stop_time {
            if !(stop.is_finite() && stop >= start_time) {
                return Err(self.error(format!(
                    "{CALL}: stopTime {stop:e} is not a finite time at or after startTime {start_time:e}"
                )));
            }
        }
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(self.error(format!("{CALL}: tolerance {tol:e} is not positive")));
            }
        }
        self.start_time = start_time;
        self.time = start_time;
        self.stop_time = stop_time;
        for p in &mut self.inputs {
            p.t0 = start_time;
        }
        self.state = InitializationMode;
        self.dirty = true;
        Ok(())
    }

    /// Initialization Mode: recompute the initial values if a set made them stale.
    pub(crate) fn refresh(&mut self, call: &str) -> CallResult {
        if self.me_stale
            && self.interface == Interface::ModelExchange
            && matches!(self.state, EventMode | ContinuousTimeMode)
        {
            return self.me_refresh(call);
        }
        if self.dirty && self.state == InitializationMode {
            if let Err(e) = self.model.initialize(&mut self.values, self.start_time) {
                return Err(self.error(format!("{call}: initialization failed: {e}")));
            }
            let bounded = self.bounded_outputs.iter().copied();
            if let Err(e) = outputs_in_range(bounded, &self.values) {
                return Err(self.error(format!("{call}: initialization failed: {e}")));
            }
            self.dirty = false;
        }
        Ok(())
    }

    /// fmi3ExitInitializationMode: to Event Mode with eventModeUsed, else to Step Mode
    /// (`2_3:432-437`).
    pub fn exit_initialization_mode(&mut self) -> CallResult {
        self.check(Call::ExitInitializationMode)?;
        self.dirty = true;
        self.refresh("fmi3ExitInitializationMode")?;
        self.set_since_step = false;
        if self.interface == Interface::ModelExchange {
            // Event Mode at the start time (`2_3_common_states.adoc:432`), the first event
            // iteration to come.
            self.state = EventMode;
            self.me = MeSnapshot {
                committed_time: self.time,
                ..Default::default()
            };
            self.me_stale = true;
        } else if self.event_mode_used {
            self.begin_event();
        } else {
            self.state = StepMode;
        }
        Ok(())
    }

    /// A new super-dense time instant in Event Mode.
    fn begin_event(&mut self) {
        self.state = EventMode;
        self.event_base = Some(self.model.clone());
        self.event_pending = false;
        self.update_needed = true;
        self.event_info = EventInfo::default();
    }

    /// fmi3EnterEventMode from Step Mode: only with eventModeUsed (`4_2:154`).
    pub fn enter_event_mode(&mut self) -> CallResult {
        const CALL: &str = "fmi3EnterEventMode";
        self.check(Call::EnterEventMode)?;
        if self.interface == Interface::ModelExchange {
            self.me_enter_event_mode();
            return Ok(());
        }
        if !self.event_mode_used {
            return Err(self.error(format!(
                "{CALL}: the instance was instantiated with eventModeUsed = fmi3False, so Event Mode must not be \
                 entered (4_2_co-simulation_api.adoc:154)"
            )));
        }
        // Inputs set in Step Mode since the last step take part in the event.
        let pending = self.set_since_step;
        self.begin_event();
        self.event_pending = pending;
        self.set_since_step = false;
        Ok(())
    }

    /// Event Mode: evaluate the event for the inputs and clocks as set, from the model at the
    /// start of the instant ([`Model::clock_event`]).
    pub(crate) fn evaluate_event(&mut self, call: &'static str) -> CallResult {
        if !self.event_pending {
            return Ok(());
        }
        let Some(base) = self.event_base.as_ref() else {
            return Err(self.error(format!(
                "{call}: internal error: Event Mode without the model of the instant"
            )));
        };
        let mut model = base.clone();
        let mut values = self.values.clone();
        // The input clocks: an active output clock is the FMU's own tick, already applied by
        // the step that raised it ([`Model::output_clock_active`]).
        let active: Vec<Vr> = M::CLOCKS
            .iter()
            .zip(&self.clocks)
            .filter(|(c, &a)| a && c.causality == Causality::Input)
            .map(|(c, _)| c.vr)
            .collect();
        let result = {
            let events = self.events(call);
            model.clock_event(&mut values, &active, self.time, &events)
        };
        let t = Num(self.time);
        match result {
            Ok(info) => {
                self.model = model;
                self.values = values;
                self.event_info = info;
                self.event_pending = false;
                Ok(())
            }
            Err(StepError::Discard(e)) => {
                Err(self.refuse(Refused::Discard, format!("{call} at t = {t}: {e}")))
            }
            Err(StepError::Error(e)) => Err(self.error(format!("{call} at t = {t}: {e}"))),
        }
    }

    /// fmi3UpdateDiscreteStates: the converged event at the current time. The clocks active
    /// during it are deactivated (`2_3:575`), and the next iteration starts from its result.
    pub fn update_discrete_states(&mut self) -> CallResult<DiscreteStates> {
        const CALL: &str = "fmi3UpdateDiscreteStates";
        self.check(Call::UpdateDiscreteStates)?;
        if self.interface == Interface::ModelExchange {
            return self.me_update_discrete_states();
        }
        self.evaluate_event(CALL)?;
        let info = std::mem::take(&mut self.event_info);
        let output_active = M::CLOCKS
            .iter()
            .zip(&self.clocks)
            .any(|(c, &a)| a && c.causality == Causality::Output);
        self.ticks_handled |= output_active;
        self.clocks.fill(false);
        self.event_base = Some(self.model.clone());
        self.update_needed = false;
        Ok(DiscreteStates {
            discrete_states_need_update: info.new_discrete_states_needed,
            terminate_simulation: info.terminate_simulation,
            nominals_of_continuous_states_changed: false,
            values_of_continuous_states_changed: false,
            next_event_time: info.next_event_time,
        })
    }

    /// fmi3EnterStepMode: after at least one fmi3UpdateDiscreteStates of this instant.
    pub fn enter_step_mode(&mut self) -> CallResult {
        const CALL: &str = "fmi3EnterStepMode";
        self.check(Call::EnterStepMode)?;
        if self.update_needed {
            return Err(self.error(format!(
                "{CALL}: fmi3UpdateDiscreteStates was not called since the event began or since a clock was set \
                 (it must be called at least once per super-dense time instant, 2_3_common_states.adoc:625)"
            )));
        }
        // Inputs set after the last update: the outputs follow them before the step.
        self.evaluate_event(CALL)?;
        self.event_base = None;
        self.set_since_step = false;
        self.state = StepMode;
        Ok(())
    }

    /// Step Mode: an output clock that the last fmi3DoStep activated, whose event the importer
    /// has not yet handled in Event Mode.
    pub(crate) fn pending_output_clock(&self) -> Option<&'static Clock> {
        M::CLOCKS
            .iter()
            .zip(&self.clocks)
            .find(|(c, &a)| a && c.causality == Causality::Output)
            .map(|(c, _)| c)
    }

    /// The clock of a value reference, or fmi3Error naming what the value reference is.
    fn clock(&mut self, call: &str, vr: Vr) -> CallResult<(usize, &'static Clock)> {
        let n = M::INFO.variables.len();
        if let Some(i) = (vr as usize)
            .checked_sub(n)
            .filter(|&i| i < M::CLOCKS.len())
        {
            return Ok((i, &M::CLOCKS[i]));
        }
        Err(match M::INFO.variable(vr) {
            Some(v) => self.error(format!(
                "{call}: value reference {vr} is '{}', a {} variable, not a Clock",
                v.name,
                type_name(v.ty)
            )),
            None if vr == time_vr::<M>() => self.refuse_time(call, vr, "a Clock"),
            None => self.unknown(call, vr),
        })
    }

    fn unknown(&mut self, call: &str, vr: Vr) -> Refused {
        if let Some(k) = event_indicator_of::<M>(vr) {
            let name = event_indicator_name(k);
            return self.error(format!(
                "{call}: value reference {vr} is '{name}', an event indicator (a Float64 that only \
                 fmi3GetFloat64 reads): this call does not take it"
            ));
        }
        let (n, c, z) = (
            M::INFO.variables.len(),
            M::CLOCKS.len(),
            event_indicator_count::<M>(),
        );
        let last = time_vr::<M>() as usize + z;
        self.error(format!(
            "{call}: unknown value reference {vr} (this FMU has {n} variables, {c} clocks, the independent variable \
             '{TIME_NAME}' and {z} event indicators, value references 0 to {last})"
        ))
    }

    /// The refusal of the independent variable `time` in a call that does not take it.
    fn refuse_time(&mut self, call: &str, vr: Vr, what: &str) -> Refused {
        if call.starts_with("fmi3Set") {
            self.error(format!(
                "{call}: value reference {vr} is '{TIME_NAME}', the independent variable: it cannot be set \
                 (2_4_common_schema.adoc:977)"
            ))
        } else {
            self.error(format!(
                "{call}: value reference {vr} is '{TIME_NAME}', the independent variable (a Float64), not {what}"
            ))
        }
    }

    /// fmi3SetClock: input clocks, in Event Mode. A clock can be set inactive only with
    /// canBeDeactivated (`2_3:574`); ours are not.
    pub fn set_clock(&mut self, vrs: &[Vr], active: &[bool]) -> CallResult {
        const CALL: &str = "fmi3SetClock";
        self.check(Call::SetClock)?;
        if vrs.len() != active.len() {
            return Err(self.error(format!(
                "{CALL}: {} value references but {} values",
                vrs.len(),
                active.len()
            )));
        }
        for (&vr, &a) in vrs.iter().zip(active) {
            let (_, c) = self.clock(CALL, vr)?;
            if c.causality != Causality::Input {
                return Err(self.error(format!(
                    "{CALL}: clock '{}' is an {} clock: only input clocks are set by the importer \
                     (2_3_common_states.adoc:563)",
                    c.name,
                    c.causality.xml_name()
                )));
            }
            if !a && !c.can_be_deactivated {
                return Err(self.error(format!(
                    "{CALL}: clock '{}' has canBeDeactivated = false, so it cannot be set to fmi3ClockInactive \
                     (2_3_common_states.adoc:574)",
                    c.name
                )));
            }
        }
        for (&vr, &a) in vrs.iter().zip(active) {
            let i = vr as usize - M::INFO.variables.len();
            if self.clocks[i] != a {
                self.clocks[i] = a;
                self.event_pending = self.interface == Interface::CoSimulation;
            }
        }
        if !vrs.is_empty() {
            match self.interface {
                Interface::CoSimulation => self.update_needed = true,
                // Model Exchange applies the clocks at fmi3UpdateDiscreteStates, which must
                // follow before Continuous-Time Mode.
                Interface::ModelExchange => self.me.discrete_done = false,
            }
        }
        Ok(())
    }

    /// fmi3GetClock: the activation of clocks, in Event Mode.
    pub fn get_clock(&mut self, vrs: &[Vr], out: &mut [bool]) -> CallResult {
        const CALL: &str = "fmi3GetClock";
        self.check(Call::GetClock)?;
        if vrs.len() != out.len() {
            return Err(self.error(format!(
                "{CALL}: {} value references but {} values",
                vrs.len(),
                out.len()
            )));
        }
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            let (i, _) = self.clock(CALL, vr)?;
            *o = self.clocks[i];
        }
        Ok(())
    }

    /// The variable of a value reference of type `ty`, or fmi3Error naming what it is.
    fn lookup(&mut self, call: &str, vr: Vr, ty: VarType) -> CallResult<&'static Variable> {
        match M::INFO.variable(vr) {
            Some(v) if v.ty == ty => Ok(v),
            Some(v) => Err(self.error(format!(
                "{call}: value reference {vr} is '{}', a {} variable, not {}",
                v.name,
                type_name(v.ty),
                type_name(ty)
            ))),
            None if vr == time_vr::<M>() => {
                let what = match ty {
                    VarType::Real => "a variable this call takes",
                    other => type_name(other),
                };
                Err(self.refuse_time(call, vr, what))
            }
            None => {
                let n = M::INFO.variables.len();
                if let Some(c) = (vr as usize).checked_sub(n).and_then(|i| M::CLOCKS.get(i)) {
                    let name = c.name;
                    Err(self.error(format!(
                        "{call}: value reference {vr} is '{name}', a Clock, not {} (clocks are set and got with \
                         fmi3SetClock and fmi3GetClock)",
                        type_name(ty)
                    )))
                } else {
                    Err(self.unknown(call, vr))
                }
            }
        }
    }

    /// A variable of another type than the table has (Float32, Int8, ..., Binary): none of
    /// ours, so every value reference is refused with what it is.
    pub fn refuse_type(&mut self, call: &str, type_name: &str, vrs: &[Vr]) -> CallResult {
        let family = if call.starts_with("fmi3Set") {
            Call::Set
        } else {
            Call::Get
        };
        self.check_named(family, call)?;
        match vrs.first() {
            None => Ok(()),
            Some(&vr) => Err(match M::INFO.variable(vr) {
                Some(v) => self.error(format!(
                    "{call}: value reference {vr} is '{}', a {} variable, not {type_name} (this FMU has no {type_name} \
                     variables)",
                    v.name,
                    self::type_name(v.ty)
                )),
                None if vr == time_vr::<M>() => self.refuse_time(call, vr, type_name),
                None => {
                    let n = M::INFO.variables.len();
                    match (vr as usize).checked_sub(n).and_then(|i| M::CLOCKS.get(i)) {
                        Some(c) => {
                            let name = c.name;
                            self.error(format!(
                                "{call}: value reference {vr} is '{name}', a Clock, not {type_name}"
                            ))
                        }
                        None => self.unknown(call, vr),
                    }
                }
            }),
        }
    }

    /// The get frame: state, lengths, then the values the state needs.
    fn check_get(&mut self, call: &'static str, n_vrs: usize, n_values: usize) -> CallResult {
        self.check_named(Call::Get, call)?;
        if n_vrs != n_values {
            return Err(self.error(format!(
                "{call}: {n_vrs} value references but {n_values} values (every variable of this FMU is a scalar)"
            )));
        }
        match self.state {
            InitializationMode => self.refresh(call),
            EventMode | ContinuousTimeMode if self.interface == Interface::ModelExchange => {
                self.refresh(call)
            }
            EventMode => self.evaluate_event(call),
            StepMode if self.set_since_step => Err(self.error(format!(
                "{call} after fmi3Set{{VariableType}} without fmi3DoStep in between is not allowed in Step Mode \
                 (4_2_co-simulation_api.adoc:66)"
            ))),
            _ => Ok(()),
        }
    }

    pub fn get_float64(&mut self, vrs: &[Vr], out: &mut [f64]) -> CallResult {
        const CALL: &str = "fmi3GetFloat64";
        self.check_get(CALL, vrs.len(), out.len())?;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            if vr == time_vr::<M>() {
                // The independent variable: its value is inquired like any other (2_4:978).
                *o = self.time;
                continue;
            }
            if let Some(k) = event_indicator_of::<M>(vr) {
                *o = self.event_indicator(CALL, k)?;
                continue;
            }
            self.lookup(CALL, vr, VarType::Real)?;
            *o = self.values.real[vr as usize];
        }
        Ok(())
    }

    pub fn get_int32(&mut self, vrs: &[Vr], out: &mut [i32]) -> CallResult {
        const CALL: &str = "fmi3GetInt32";
        self.check_get(CALL, vrs.len(), out.len())?;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            self.lookup(CALL, vr, VarType::Integer)?;
            *o = self.values.integer[vr as usize];
        }
        Ok(())
    }

    pub fn get_boolean(&mut self, vrs: &[Vr], out: &mut [bool]) -> CallResult {
        const CALL: &str = "fmi3GetBoolean";
        self.check_get(CALL, vrs.len(), out.len())?;
        for (&vr, o) in vrs.iter().zip(out.iter_mut()) {
            self.lookup(CALL, vr, VarType::Boolean)?;
            *o = self.values.boolean[vr as usize];
        }
        Ok(())
    }

    pub fn get_string(&mut self, vrs: &[Vr]) -> CallResult<Vec<String>> {
        const CALL: &str = "fmi3GetString";
        self.check_get(CALL, vrs.len(), vrs.len())?;
        let mut out = Vec::with_capacity(vrs.len());
        for &vr in vrs {
            self.lookup(CALL, vr, VarType::String)?;
            out.push(self.values.string[vr as usize].clone());
        }
        Ok(out)
    }

    /// May the variable be set in the current state? Instantiated: variability ≠ constant and
    /// initial exact or approx (`2_3:231`; inputs, whose initial is exact in FMI 3.0, included,
    /// `:232`); Initialization Mode: variability ≠ constant and initial exact (`2_3:357`);
    /// Event Mode: inputs and tunable parameters (`2_3:556`; the continuous-time states it also
    /// names are Model Exchange's); Step Mode: inputs and tunable parameters (`4_2:52-55`).
    fn settable(&self, v: &Variable) -> bool {
        let input = v.causality == Causality::Input;
        let not_constant = v.variability != Variability::Constant;
        match self.state {
            Instantiated => {
                not_constant
                    && (input || matches!(v.initial, Some(Initial::Exact | Initial::Approx)))
            }
            InitializationMode => not_constant && (input || v.initial == Some(Initial::Exact)),
            EventMode | StepMode => v.settable_in_step_mode(),
            // Continuous-time inputs and continuous states (`3_2_model_exchange_api.adoc:79`).
            ContinuousTimeMode => {
                (input && v.variability == Variability::Continuous)
                    || self.states.iter().any(|(s, _)| *s == v.vr)
            }
            Terminated => false,
        }
    }

    /// The set frame: state and lengths, then each variable: its type, whether it may be set
    /// now, and its value (`check`), so that a refused call changes nothing.
    fn check_set(
        &mut self,
        call: &'static str,
        vrs: &[Vr],
        n_values: usize,
        ty: VarType,
        mut check: impl FnMut(usize, &Variable) -> Option<String>,
    ) -> CallResult {
        self.check_named(Call::Set, call)?;
        if vrs.len() != n_values {
            return Err(self.error(format!(
                "{call}: {} value references but {n_values} values (every variable of this FMU is a scalar)",
                vrs.len()
            )));
        }
        for (k, &vr) in vrs.iter().enumerate() {
            let v = self.lookup(call, vr, ty)?;
            if !self.settable(v) {
                let state = self.state.name();
                return Err(self.error(format!(
                    "{call}: variable '{}' ({}, {}) cannot be set in {state}",
                    v.name,
                    v.causality.xml_name(),
                    v.variability.xml_name()
                )));
            }
            if let Some(why) = check(k, v) {
                return Err(self.error(format!("{call}: {why}")));
            }
        }
        Ok(())
    }

    /// After values were set: what is stale now.
    fn mark_set(&mut self, n: usize) {
        if n == 0 {
            return;
        }
        if self.interface == Interface::ModelExchange {
            self.me_stale = true;
        }
        match self.state {
            Instantiated | InitializationMode => self.dirty = true,
            // Model Exchange: a value set at an event takes effect through the event
            // iteration: fmi3UpdateDiscreteStates must follow before Continuous-Time Mode.
            EventMode if self.interface == Interface::ModelExchange => {
                self.me.discrete_done = false
            }
            EventMode => self.event_pending = true,
            StepMode => self.set_since_step = true,
            ContinuousTimeMode | Terminated => {}
        }
    }

    pub fn set_float64(&mut self, vrs: &[Vr], vals: &[f64]) -> CallResult {
        self.check_set("fmi3SetFloat64", vrs, vals.len(), VarType::Real, |k, v| {
            let x = vals[k];
            let unit = v.unit.unwrap_or("1");
            if !x.is_finite() {
                Some(format!("value {x} for '{}' is not finite", v.name))
            } else if v.min.is_some_and(|m| x < m) || v.max.is_some_and(|m| x > m) {
                Some(format!(
                    "value {} for '{}' is outside [{}, {}] [{unit}]",
                    Num(x),
                    v.name,
                    Num(v.min.unwrap_or(f64::NEG_INFINITY)),
                    Num(v.max.unwrap_or(f64::INFINITY))
                ))
            } else {
                None
            }
        })?;
        if self.state == ContinuousTimeMode {
            // A continuous state set by its variable: the state vector with this value.
            self.set_states_by_variable(vrs, vals);
        }
        let t = self.time;
        for (&vr, &x) in vrs.iter().zip(vals) {
            self.values.real[vr as usize] = x;
            // FMI 3.0 has no input derivatives: the input is held over the step.
            self.inputs[vr as usize] = InputPolynomial {
                value: x,
                t0: t,
                d1: 0.0,
                d2: 0.0,
            };
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn set_int32(&mut self, vrs: &[Vr], vals: &[i32]) -> CallResult {
        self.check_set("fmi3SetInt32", vrs, vals.len(), VarType::Integer, |k, v| {
            let x = vals[k] as f64;
            (v.min.is_some_and(|m| x < m) || v.max.is_some_and(|m| x > m)).then(|| {
                format!(
                    "value {x} for '{}' is outside [{}, {}]",
                    v.name,
                    v.min.unwrap_or(f64::NEG_INFINITY),
                    v.max.unwrap_or(f64::INFINITY)
                )
            })
        })?;
        for (&vr, &x) in vrs.iter().zip(vals) {
            self.values.integer[vr as usize] = x;
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn set_boolean(&mut self, vrs: &[Vr], vals: &[bool]) -> CallResult {
        self.check_set(
            "fmi3SetBoolean",
            vrs,
            vals.len(),
            VarType::Boolean,
            |_, _| None,
        )?;
        for (&vr, &x) in vrs.iter().zip(vals) {
            self.values.boolean[vr as usize] = x;
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    pub fn set_string(&mut self, vrs: &[Vr], vals: &[String]) -> CallResult {
        self.check_set("fmi3SetString", vrs, vals.len(), VarType::String, |_, _| {
            None
        })?;
        for (&vr, x) in vrs.iter().zip(vals) {
            self.values.string[vr as usize] = x.clone();
        }
        self.mark_set(vrs.len());
        Ok(())
    }

    /// fmi3DoStep: the model's [`Model::do_step`] with the Float64 inputs held (constant
    /// polynomials). fmi3Discard leaves the instance as before the call (`4_2:121`).
    pub fn do_step(
        &mut self,
        current_communication_point: f64,
        communication_step_size: f64,
    ) -> CallResult<StepOutcome> {
        const CALL: &str = "fmi3DoStep";
        let (tc, h) = (current_communication_point, communication_step_size);
        self.check(Call::DoStep)?;
        let tol = TIME_TOLERANCE * self.time.abs().max(1.0);
        if !(h > 0.0 && h.is_finite()) {
            return Err(self.error(format!(
                "{CALL}: communicationStepSize {h:e} must be positive and finite (4_2_co-simulation_api.adoc:93)"
            )));
        }
        if !tc.is_finite() || (tc - self.time).abs() > tol {
            return Err(self.error(format!(
                "{CALL}: currentCommunicationPoint {tc:e} does not continue the last step, which ended at {:e}",
                self.time
            )));
        }
        if let Some(stop) = self.stop_time {
            if tc + h > stop + tol {
                return Err(self.error(format!(
                    "{CALL}: step to {:e} goes past stopTime {stop:e} (2_3_common_states.adoc:312)",
                    tc + h
                )));
            }
        }
        if let Some(c) = self.pending_output_clock() {
            return Err(self.error(format!(
                "{CALL}: the last fmi3DoStep returned eventHandlingNeeded = fmi3True (the output clock '{}' ticked at \
                 t = {}): the importer has to enter Event Mode with fmi3EnterEventMode before the next step \
                 (4_2_co-simulation_api.adoc:105, :148)",
                c.name,
                Num(self.time)
            )));
        }
        let t = self.time;
        let events = Events {
            sink: &self.sink,
            events: self.category_enabled("logEvents"),
            warnings: self.category_enabled("logStatusWarning"),
            model: M::INFO.model_identifier,
            call: CALL,
        };
        // Model::do_step leaves the model and the values untouched when it fails.
        let result = self
            .model
            .do_step(&mut self.values, &self.inputs, t, h, &events);
        match result {
            Ok(()) => {
                self.time = t + h;
                self.set_since_step = false;
                match outputs_in_range(self.bounded_outputs.iter().copied(), &self.values) {
                    Ok(()) => self.out_of_range_warned = false,
                    Err(e) if !self.out_of_range_warned => {
                        self.out_of_range_warned = true;
                        self.warn(&format!(
                            "{CALL} at t = {}: {e}; said once until it is back within its range",
                            Num(tc)
                        ));
                    }
                    Err(_) => {}
                }
                // The output clocks the step ticked: active until fmi3UpdateDiscreteStates
                // (2_3:575), announced by eventHandlingNeeded (only with eventModeUsed,
                // `4_2:106`, which an FMU with clocks requires).
                let mut ticked = false;
                self.ticks_handled = false;
                if self.event_mode_used {
                    for (c, a) in M::CLOCKS.iter().zip(self.clocks.iter_mut()) {
                        if c.causality == Causality::Output && self.model.output_clock_active(c.vr)
                        {
                            *a = true;
                            ticked = true;
                        }
                    }
                }
                if ticked && self.category_enabled("logEvents") {
                    self.log(
                        Status::Ok,
                        &format!(
                            "{CALL}: output clock active at t = {}: eventHandlingNeeded = fmi3True",
                            Num(self.time)
                        ),
                    );
                }
                Ok(StepOutcome {
                    event_handling_needed: ticked,
                    terminate_simulation: false,
                    early_return: false,
                    last_successful_time: self.time,
                })
            }
            Err(StepError::Discard(msg)) => Err(self.refuse(
                Refused::Discard,
                format!(
                    "{CALL} at t = {}: {msg}; the instance is as before the call",
                    Num(tc)
                ),
            )),
            Err(StepError::Error(msg)) => {
                Err(self.error(format!("{CALL} at t = {}: {msg}", Num(tc))))
            }
        }
    }

    /// fmi3GetOutputDerivatives, up to the model's maxOutputDerivativeOrder.
    pub fn get_output_derivatives(
        &mut self,
        vrs: &[Vr],
        orders: &[i32],
        out: &mut [f64],
    ) -> CallResult {
        const CALL: &str = "fmi3GetOutputDerivatives";
        self.check(Call::GetOutputDerivatives)?;
        if vrs.len() != orders.len() || vrs.len() != out.len() {
            return Err(self.error(format!(
                "{CALL}: {} value references, {} orders and {} values",
                vrs.len(),
                orders.len(),
                out.len()
            )));
        }
        let max = M::INFO.capabilities.max_output_derivative_order as i32;
        for ((&vr, &order), o) in vrs.iter().zip(orders).zip(out.iter_mut()) {
            let v = self.lookup(CALL, vr, VarType::Real)?;
            if v.causality != Causality::Output || v.variability != Variability::Continuous {
                return Err(self.error(format!("{CALL}: '{}' is not a continuous output", v.name)));
            }
            if order < 1 || order > max {
                return Err(self.error(format!(
                    "{CALL}: order {order} for '{}' is outside 1..={max} (maxOutputDerivativeOrder)",
                    v.name
                )));
            }
            match self.model.output_derivative(&self.values, vr, order as u32) {
                Ok(d) if d.is_finite() => *o = d,
                Ok(d) => {
                    return Err(self.error(format!("{CALL}: derivative of '{}' is {d}", v.name)))
                }
                Err(e) => return Err(self.error(format!("{CALL}: '{}': {e}", v.name))),
            }
        }
        Ok(())
    }

    /// fmi3Terminate.
    pub fn terminate(&mut self) -> CallResult {
        self.check(Call::Terminate)?;
        self.state = Terminated;
        self.event_base = None;
        Ok(())
    }

    /// fmi3Reset: as if just instantiated (`2_3:182`), with the logging settings kept.
    pub fn reset(&mut self) -> CallResult {
        self.check(Call::Reset)?;
        let (values, inputs, model) = Self::fresh();
        self.values = values;
        self.inputs = inputs;
        self.model = model;
        self.state = Instantiated;
        self.time = 0.0;
        self.start_time = 0.0;
        self.stop_time = None;
        self.clocks.fill(false);
        self.ticks_handled = false;
        self.dirty = true;
        self.set_since_step = false;
        self.event_base = None;
        self.event_pending = false;
        self.update_needed = false;
        self.event_info = EventInfo::default();
        self.out_of_range_warned = false;
        self.me = MeSnapshot::default();
        self.me_stale = true;
        Ok(())
    }
}
