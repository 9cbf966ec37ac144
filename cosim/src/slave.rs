//! What the loop needs of an FMU instance ([`Slave`]), the errors it reports, and the
//! implementation for the FMI layer's safe [`Instance`] (the Rust tests and the benchmark drive
//! the FMUs that way; the native master implements [`Slave`] for instances of the shared
//! libraries).

use std::cell::RefCell;
use std::fmt;

use fmi2_slave::{CallResult, Instance, LogSink, Model, Status, VarType, Vr};

use crate::scenario::Value;

/// fmi2Status names, by code.
pub const STATUS: [&str; 6] = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"];

/// A call that failed, or a master-side error (`status` None).
#[derive(Clone, Debug, PartialEq)]
pub struct Error {
    /// The instance name ("plant", "controller"); empty for a master-side error.
    pub fmu: String,
    /// The call, e.g. "fmi2SetReal" or "fmi2DoStep(t = 0.5, h = 1e-05)", or the master's message.
    pub call: String,
    /// The variables the call was about (may be empty).
    pub variables: Vec<String>,
    /// The fmi2Status code the FMU answered with.
    pub status: Option<u32>,
    /// The last messages the instance logged (oldest first), "[Status] text".
    pub messages: Vec<String>,
}

impl Error {
    /// An error of the master itself (bad scenario, bad argument), not of an FMU call.
    pub fn master(message: impl Into<String>) -> Error {
        Error {
            fmu: String::new(),
            call: message.into(),
            variables: Vec::new(),
            status: None,
            messages: Vec::new(),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let Some(status) = self.status else {
            return f.write_str(&self.call);
        };
        let what = if self.variables.is_empty() {
            String::new()
        } else {
            format!("({})", self.variables.join(", "))
        };
        let status = STATUS.get(status as usize).copied().unwrap_or("?");
        let log = if self.messages.is_empty() {
            "no message logged".to_string()
        } else {
            self.messages.join("; ")
        };
        write!(
            f,
            "{}: {}{what} returned {status}: {log}",
            self.fmu, self.call
        )
    }
}

impl std::error::Error for Error {}

impl From<String> for Error {
    fn from(s: String) -> Self {
        Error::master(s)
    }
}

impl From<&str> for Error {
    fn from(s: &str) -> Self {
        Error::master(s)
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Value references of a group of variables of one type, with their names for messages.
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    pub vrs: Vec<Vr>,
    pub names: Vec<String>,
}

/// An FMU instance as the loop drives it: the FMI 2.0 calls of a co-simulation master, each
/// returning an [`Error`] that names the instance, the call and the variables when the FMU
/// answers with a status above fmi2Warning.
pub trait Slave {
    /// The instance name, for messages.
    fn name(&self) -> &str;
    /// The value reference and type of a variable, by name (from the modelDescription).
    fn variable(&self, name: &str) -> Option<(Vr, VarType)>;
    /// Every variable's name, for the message about a name that does not exist.
    fn variable_names(&self) -> Vec<&str>;

    /// The error for a variable `name` that this FMU does not have.
    fn no_variable(&self, name: &str) -> Error {
        Error::master(format!(
            "{}: no variable '{name}' (have: {})",
            self.name(),
            self.variable_names().join(", ")
        ))
    }
    fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<()>;
    fn enter_initialization_mode(&mut self) -> Result<()>;
    fn exit_initialization_mode(&mut self) -> Result<()>;
    fn get_real(&mut self, g: &Group, out: &mut [f64]) -> Result<()>;
    fn set_real(&mut self, g: &Group, values: &[f64]) -> Result<()>;
    fn get_integer(&mut self, g: &Group, out: &mut [i32]) -> Result<()>;
    fn set_integer(&mut self, g: &Group, values: &[i32]) -> Result<()>;
    fn get_boolean(&mut self, g: &Group, out: &mut [bool]) -> Result<()>;
    fn set_boolean(&mut self, g: &Group, values: &[bool]) -> Result<()>;
    /// fmi2GetRealOutputDerivatives: `g` lists the variable once per entry of `orders`.
    fn get_real_output_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<()>;
    /// fmi2SetRealInputDerivatives: `g` lists the variable once per entry of `orders`.
    fn set_real_input_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        values: &[f64],
    ) -> Result<()>;
    fn do_step(&mut self, t: f64, h: f64) -> Result<()>;

    /// FMI 3.0: the input clock `name` (a group of one), for [`Slave::clock_event`]. FMI 2.0
    /// has no clocks: the default refuses.
    fn input_clock(&self, name: &str) -> Result<Group> {
        Err(Error::master(format!(
            "{}: no input clock '{name}': clocks are FMI 3.0's",
            self.name()
        )))
    }

    /// FMI 3.0, after fmi3DoStep: an event at the communication point it reached with the input
    /// clocks `clock` active (fmi3EnterEventMode, fmi3SetClock, fmi3UpdateDiscreteStates,
    /// fmi3EnterStepMode). FMI 2.0 has no clocks: the default refuses.
    fn clock_event(&mut self, clock: &Group) -> Result<()> {
        Err(Error::master(format!(
            "{}: no input clock '{}': clocks are FMI 3.0's",
            self.name(),
            clock.names.join(", ")
        )))
    }

    /// FMI 3.0: the output clock `name` (a group of one), for [`Slave::do_step_ticked`]. FMI
    /// 2.0 has no clocks: the default refuses.
    fn output_clock(&self, name: &str) -> Result<Group> {
        Err(Error::master(format!(
            "{}: no output clock '{name}': clocks are FMI 3.0's",
            self.name()
        )))
    }

    /// FMI 3.0: fmi3DoStep, and when it returns eventHandlingNeeded, Event Mode with
    /// fmi3GetClock of the output clock `clock`, fmi3UpdateDiscreteStates (which deactivates
    /// it, `2_3:575`) and fmi3EnterStepMode: whether the step ticked the clock. The default
    /// refuses.
    fn do_step_ticked(&mut self, _t: f64, _h: f64, clock: &Group) -> Result<bool> {
        Err(Error::master(format!(
            "{}: no output clock '{}': clocks are FMI 3.0's",
            self.name(),
            clock.names.join(", ")
        )))
    }

    /// FMI 3.0, after fmi3DoStep: [`Slave::clock_event`] with the Float64 inputs `g` set to
    /// `values` in the Event Mode before the clock. The default refuses.
    fn clock_event_with_inputs(
        &mut self,
        clock: &Group,
        _g: &Group,
        _values: &[f64],
    ) -> Result<()> {
        Err(Error::master(format!(
            "{}: no input clock '{}': clocks are FMI 3.0's",
            self.name(),
            clock.names.join(", ")
        )))
    }

    /// The value references of `names`, all of type `ty`.
    fn group(&self, names: &[&str], ty: VarType) -> Result<Group> {
        let mut vrs = Vec::with_capacity(names.len());
        for name in names {
            match self.variable(name) {
                Some((vr, t)) if t == ty => vrs.push(vr),
                Some((_, t)) => {
                    return Err(Error::master(format!(
                        "{}: '{name}' is a {} variable, not {}",
                        self.name(),
                        t.xml_name(),
                        ty.xml_name()
                    )))
                }
                None => return Err(self.no_variable(name)),
            }
        }
        Ok(Group {
            vrs,
            names: names.iter().map(|n| n.to_string()).collect(),
        })
    }

    /// Set a parameter by name from a scenario value (a number for Real and Integer
    /// variables, true/false or a number for Boolean ones).
    fn set_parameter(&mut self, name: &str, value: &Value) -> Result<()> {
        let (vr, ty) = self.variable(name).ok_or_else(|| self.no_variable(name))?;
        let g = Group {
            vrs: vec![vr],
            names: vec![name.to_string()],
        };
        match (ty, value) {
            (VarType::Real, Value::Number(x)) => self.set_real(&g, &[*x]),
            (VarType::Real, Value::Bool(x)) => self.set_real(&g, &[*x as i32 as f64]),
            (VarType::Integer, Value::Number(x)) if x.fract() == 0.0 => {
                self.set_integer(&g, &[*x as i32])
            }
            (VarType::Integer, Value::Bool(x)) => self.set_integer(&g, &[*x as i32]),
            (VarType::Boolean, Value::Bool(x)) => self.set_boolean(&g, &[*x]),
            (VarType::Boolean, Value::Number(x)) => self.set_boolean(&g, &[*x != 0.0]),
            (ty, value) => Err(Error::master(format!(
                "{}: '{name}' is a {} variable and cannot be set to {value:?}",
                self.name(),
                ty.xml_name()
            ))),
        }
    }

    /// One Real variable by name (setup and recording, not the hot path).
    fn real(&mut self, name: &str) -> Result<f64> {
        let g = self.group(&[name], VarType::Real)?;
        let mut out = [0.0];
        self.get_real(&g, &mut out)?;
        Ok(out[0])
    }
}

/// The messages an instance logged, for the errors the loop reports.
pub trait Messages {
    /// The last `n` messages, oldest first, as "[Status] text".
    fn recent(&self, n: usize) -> Vec<String>;
}

/// A log sink that keeps every message (status, category, text): for tests and tools that
/// look at what the FMU said.
#[derive(Default)]
pub struct Log(pub RefCell<Vec<(Status, String, String)>>);

impl LogSink for Log {
    fn log(&self, status: Status, category: &str, message: &str) {
        self.0
            .borrow_mut()
            .push((status, category.to_string(), message.to_string()));
    }
}

impl Messages for Log {
    fn recent(&self, n: usize) -> Vec<String> {
        let all = self.0.borrow();
        all[all.len().saturating_sub(n)..]
            .iter()
            .map(|(s, _, m)| format!("[{}] {m}", STATUS[*s as usize]))
            .collect()
    }
}

impl Log {
    /// The texts of all messages so far.
    pub fn texts(&self) -> Vec<String> {
        self.0.borrow().iter().map(|(_, _, m)| m.clone()).collect()
    }
}

/// A sink that drops everything (the benchmark's).
pub struct Silent;

impl LogSink for Silent {
    fn log(&self, _: Status, _: &str, _: &str) {}
}

impl Messages for Silent {
    fn recent(&self, _: usize) -> Vec<String> {
        Vec::new()
    }
}

/// How many of an instance's last messages an error quotes.
pub const QUOTED_MESSAGES: usize = 5;

/// An FMU of this workspace through the FMI layer in safe Rust (no C ABI, no library loading),
/// with the instance name it was created with.
pub struct Safe<M: Model, L: LogSink + Messages> {
    pub instance: Instance<M, L>,
}

/// The instance's own API (values, snapshots, the safe calls by value reference) stays at hand.
impl<M: Model, L: LogSink + Messages> std::ops::Deref for Safe<M, L> {
    type Target = Instance<M, L>;
    fn deref(&self) -> &Instance<M, L> {
        &self.instance
    }
}

impl<M: Model, L: LogSink + Messages> std::ops::DerefMut for Safe<M, L> {
    fn deref_mut(&mut self) -> &mut Instance<M, L> {
        &mut self.instance
    }
}

impl<M: Model, L: LogSink + Messages> Safe<M, L> {
    /// fmi2Instantiate with the model's own GUID.
    pub fn instantiate(name: &str, sink: L, logging_on: bool) -> Result<Self> {
        Instance::new(name, fmi2_slave::instance::guid_of::<M>(), sink, logging_on)
            .map(|instance| Safe { instance })
            .map_err(|(_, message)| Error::master(format!("{name}: {message}")))
    }

    /// fmi2Instantiate as fmi2ModelExchange with the model's own GUID.
    pub fn instantiate_me(name: &str, sink: L, logging_on: bool) -> Result<Self> {
        Instance::new_for(
            fmi2_slave::Interface::ModelExchange,
            name,
            fmi2_slave::instance::guid_of::<M>(),
            sink,
            logging_on,
        )
        .map(|instance| Safe { instance })
        .map_err(|(_, message)| Error::master(format!("{name}: {message}")))
    }

    fn check<T>(&self, r: CallResult<T>, call: &str, g: Option<&Group>) -> Result<T> {
        r.map_err(|refused| Error {
            fmu: self.instance.instance_name.clone(),
            call: call.to_string(),
            variables: g.map(|g| g.names.clone()).unwrap_or_default(),
            status: Some(refused.status() as u32),
            messages: self.instance.sink().recent(QUOTED_MESSAGES),
        })
    }
}

impl<M: Model, L: LogSink + Messages> Slave for Safe<M, L> {
    fn name(&self) -> &str {
        &self.instance.instance_name
    }

    fn variable(&self, name: &str) -> Option<(Vr, VarType)> {
        M::INFO.by_name(name).map(|v| (v.vr, v.ty))
    }

    fn variable_names(&self) -> Vec<&str> {
        M::INFO.variables.iter().map(|v| v.name).collect()
    }

    fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        let r = self.instance.setup_experiment(None, start, stop);
        self.check(r, "fmi2SetupExperiment", None)
    }

    fn enter_initialization_mode(&mut self) -> Result<()> {
        let r = self.instance.enter_initialization_mode();
        self.check(r, "fmi2EnterInitializationMode", None)
    }

    fn exit_initialization_mode(&mut self) -> Result<()> {
        let r = self.instance.exit_initialization_mode();
        self.check(r, "fmi2ExitInitializationMode", None)
    }

    fn get_real(&mut self, g: &Group, out: &mut [f64]) -> Result<()> {
        let r = self.instance.get_real(&g.vrs, out);
        self.check(r, "fmi2GetReal", Some(g))
    }

    fn set_real(&mut self, g: &Group, values: &[f64]) -> Result<()> {
        let r = self.instance.set_real(&g.vrs, values);
        self.check(r, "fmi2SetReal", Some(g))
    }

    fn get_integer(&mut self, g: &Group, out: &mut [i32]) -> Result<()> {
        let r = self.instance.get_integer(&g.vrs, out);
        self.check(r, "fmi2GetInteger", Some(g))
    }

    fn set_integer(&mut self, g: &Group, values: &[i32]) -> Result<()> {
        let r = self.instance.set_integer(&g.vrs, values);
        self.check(r, "fmi2SetInteger", Some(g))
    }

    fn get_boolean(&mut self, g: &Group, out: &mut [bool]) -> Result<()> {
        let r = self.instance.get_boolean(&g.vrs, out);
        self.check(r, "fmi2GetBoolean", Some(g))
    }

    fn set_boolean(&mut self, g: &Group, values: &[bool]) -> Result<()> {
        let r = self.instance.set_boolean(&g.vrs, values);
        self.check(r, "fmi2SetBoolean", Some(g))
    }

    fn get_real_output_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<()> {
        let r = self
            .instance
            .get_real_output_derivatives(&g.vrs, orders, out);
        self.check(r, "fmi2GetRealOutputDerivatives", Some(g))
    }

    fn set_real_input_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        values: &[f64],
    ) -> Result<()> {
        let r = self
            .instance
            .set_real_input_derivatives(&g.vrs, orders, values);
        self.check(r, "fmi2SetRealInputDerivatives", Some(g))
    }

    fn do_step(&mut self, t: f64, h: f64) -> Result<()> {
        let r = self.instance.do_step(t, h);
        if r.is_err() {
            let call = format!(
                "fmi2DoStep(t = {}, h = {})",
                crate::fmt_g(t, 9),
                crate::fmt_g(h, 6)
            );
            return self.check(r, &call, None);
        }
        Ok(())
    }
}

impl<M: Model, L: LogSink + Messages> crate::me::MeSlave for Safe<M, L> {
    fn number_of_states(&self) -> usize {
        fmi2_slave::me::nx::<M>()
    }

    fn number_of_event_indicators(&self) -> usize {
        fmi2_slave::me::ni::<M>()
    }

    fn set_time(&mut self, t: f64) -> Result<()> {
        let r = self.instance.set_time(t);
        self.check(r, "fmi2SetTime", None)
    }

    fn set_continuous_states(&mut self, x: &[f64]) -> Result<()> {
        let r = self.instance.set_continuous_states(x);
        self.check(r, "fmi2SetContinuousStates", None)
    }

    fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()> {
        let r = self.instance.get_continuous_states(x);
        self.check(r, "fmi2GetContinuousStates", None)
    }

    fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()> {
        let r = self.instance.get_derivatives(dx);
        self.check(r, "fmi2GetDerivatives", None)
    }

    fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<()> {
        let r = self.instance.get_event_indicators(z);
        self.check(r, "fmi2GetEventIndicators", None)
    }

    fn enter_event_mode(&mut self) -> Result<()> {
        let r = self.instance.enter_event_mode();
        self.check(r, "fmi2EnterEventMode", None)
    }

    fn new_discrete_states(&mut self) -> Result<fmi2_slave::EventInfo> {
        let r = self.instance.new_discrete_states();
        self.check(r, "fmi2NewDiscreteStates", None)
    }

    fn enter_continuous_time_mode(&mut self) -> Result<()> {
        let r = self.instance.enter_continuous_time_mode();
        self.check(r, "fmi2EnterContinuousTimeMode", None)
    }

    fn completed_integrator_step(&mut self, _no_set_prior: bool) -> Result<(bool, bool)> {
        let r = self.instance.completed_integrator_step();
        self.check(r, "fmi2CompletedIntegratorStep", None)
    }

    fn recent_messages(&self) -> Vec<String> {
        self.instance.sink().recent(QUOTED_MESSAGES)
    }
}
