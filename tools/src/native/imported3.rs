//! One instance of an FMI 3.0 Co-Simulation FMU, driven through the raw `fmi-sys` fmi3
//! binding: the FMI 3.0 [`Slave`] of the native master. The calls of the loop map to FMI 3.0 as
//! `em_mes.fmu.Fmu3` maps them: fmi2SetupExperiment's start and stop go to
//! fmi3EnterInitializationMode; with eventModeUsed (the FMU has clocks) fmi3ExitInitializationMode
//! enters Event Mode, left with fmi3UpdateDiscreteStates and fmi3EnterStepMode; fmi3DoStep runs
//! with noSetFMUStatePriorToCurrentPoint and without early return, and an
//! `eventHandlingNeeded` is handled in Event Mode (`4_2_co-simulation_api.adoc:154`). FMI 3.0
//! has no fmi3SetInputDerivatives, so [`Slave::set_real_input_derivatives`] is refused: only the
//! held couplings run. The plant's input clock is raised in Event Mode after its step
//! ([`Slave::clock_event`]).
//!
//! Every status above fmi3Warning becomes an [`Error`] naming the instance, the call, the
//! variables and the last messages the FMU logged. The FMU logs through [`log_message`], a
//! Rust function (FMI 3.0's callback is not variadic), into the same per-instance buffer as the
//! FMI 2.0 messages ([`super::messages`]). Not `Send`: create each instance on the thread that
//! uses it.

use std::cell::Cell;
use std::ffi::{c_char, CStr};
use std::marker::PhantomData;

use cosim::slave::STATUS;
use cosim::{fmt_g, Error, Group, Result, Slave};
use fmi2_slave::{VarType, Vr};
use fmi_sys::fmi3 as b;

use super::library3::Fmu3Lib;
use super::messages::{keep, messages};

/// What the logger is given back with every message: the instance's name.
pub struct InstanceEnvironment {
    pub name: String,
}

fn text(s: *const c_char) -> String {
    if s.is_null() {
        return String::new();
    }
    // SAFETY: a non-NULL fmi3String is a NUL-terminated string, valid during the call.
    unsafe { CStr::from_ptr(s) }.to_string_lossy().into_owned()
}

/// The fmi3LogMessageCallback given to every instance: the message is kept under the
/// instance's name (and echoed with `--fmu-logging`). No panic leaves it.
///
/// # Safety
///
/// `env` is NULL or the [`InstanceEnvironment`] given at instantiation (alive until the
/// instance is freed); `message` is NULL or a NUL-terminated string, as FMI 3.0 requires of an
/// FMU calling its logger.
pub unsafe extern "C" fn log_message(
    env: b::fmi3InstanceEnvironment,
    status: b::fmi3Status,
    _category: b::fmi3String,
    message: b::fmi3String,
) {
    let _ = std::panic::catch_unwind(|| {
        let name = if env.is_null() {
            "?".to_string()
        } else {
            // SAFETY: the environment is the boxed InstanceEnvironment that the instance
            // owns until fmi3FreeInstance has returned.
            unsafe { &*(env as *const InstanceEnvironment) }
                .name
                .clone()
        };
        let status = STATUS.get(status as usize).copied().unwrap_or("?status");
        keep(&name, status, &text(message));
    });
}

/// Where the instance is, as far as the master's calls go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    Instantiated,
    Initialization,
    Step,
    /// Model Exchange, initialized: Event or Continuous-Time Mode (`cosim::MeLoop` keeps
    /// track of which).
    ModelExchange,
    /// After fmi3Terminate or an fmi3Error / fmi3Fatal (`2_3_common_states.adoc:24`).
    Terminated,
}

pub struct Imported3<'a> {
    lib: &'a Fmu3Lib,
    pub name: String,
    c: b::fmi3Instance,
    _env: Box<InstanceEnvironment>,
    mode: Cell<Mode>,
    start: f64,
    stop: Option<f64>,
    /// The noSetFMUStatePriorToCurrentPoint argument of fmi3DoStep.
    pub no_set_prior: bool,
    /// Instantiated with fmi3InstantiateModelExchange ([`cosim::MeSlave`]).
    me: bool,
    _not_send: PhantomData<*mut ()>,
}

impl Drop for Imported3<'_> {
    fn drop(&mut self) {
        // SAFETY: the instance came from this library and is freed once.
        unsafe {
            if matches!(self.mode.get(), Mode::Step | Mode::ModelExchange) {
                self.lib.binding.fmi3Terminate(self.c);
            }
            self.lib.binding.fmi3FreeInstance(self.c);
        }
    }
}

/// fmi3GetXXX / fmi3SetXXX for one C type: one call, the status checked with the names.
macro_rules! get_set {
    ($get:ident, $set:ident, $t:ty, $fget:ident, $fset:ident) => {
        #[inline]
        fn $get(&mut self, g: &Group, out: &mut [$t]) -> Result<()> {
            assert_eq!(g.vrs.len(), out.len());
            // SAFETY: the arrays have the lengths passed.
            let st = unsafe {
                self.lib.binding.$fget(
                    self.c,
                    g.vrs.as_ptr(),
                    g.vrs.len(),
                    out.as_mut_ptr(),
                    out.len(),
                )
            };
            self.call(st, stringify!($fget), &g.names)
        }

        #[inline]
        fn $set(&mut self, g: &Group, values: &[$t]) -> Result<()> {
            assert_eq!(g.vrs.len(), values.len());
            // SAFETY: the arrays have the lengths passed.
            let st = unsafe {
                self.lib.binding.$fset(
                    self.c,
                    g.vrs.as_ptr(),
                    g.vrs.len(),
                    values.as_ptr(),
                    values.len(),
                )
            };
            self.call(st, stringify!($fset), &g.names)
        }
    };
}

// fmi3GetClock is read into bytes (see `do_step_ticked`): fmi3Clock must be one.
const _: () = assert!(std::mem::size_of::<b::fmi3Clock>() == 1);

/// How many fmi3UpdateDiscreteStates an event may take before the master gives up.
const MAX_UPDATES: usize = 100;

impl<'a> Imported3<'a> {
    pub(crate) fn new(
        lib: &'a Fmu3Lib,
        name: &str,
        c: b::fmi3Instance,
        env: Box<InstanceEnvironment>,
        me: bool,
    ) -> Imported3<'a> {
        Imported3 {
            lib,
            name: name.to_string(),
            c,
            _env: env,
            mode: Cell::new(Mode::Instantiated),
            start: 0.0,
            stop: None,
            no_set_prior: true,
            me,
            _not_send: PhantomData,
        }
    }

    pub fn lib(&self) -> &Fmu3Lib {
        self.lib
    }

    #[cold]
    #[inline(never)]
    fn error(&self, status: b::fmi3Status, call: &str, variables: &[String]) -> Error {
        if status >= b::fmi3Status_fmi3Error {
            self.mode.set(Mode::Terminated);
        }
        Error {
            fmu: self.name.clone(),
            call: call.to_string(),
            variables: variables.to_vec(),
            status: Some(status),
            messages: messages(&self.name),
        }
    }

    /// A call's status: above fmi3Warning an [`Error`] (fmi3Error and fmi3Fatal leave the
    /// instance in Terminated, `2_3_common_states.adoc:24`).
    #[inline(always)]
    pub(crate) fn call(&self, status: b::fmi3Status, call: &str, vars: &[String]) -> Result<()> {
        if status > b::fmi3Status_fmi3Warning {
            Err(self.error(status, call, vars))
        } else {
            Ok(())
        }
    }

    /// A master-side error about this instance, with the FMU's last messages.
    #[cold]
    fn refused(&self, what: String) -> Error {
        let log = messages(&self.name);
        let quoted = if log.is_empty() {
            "no message logged".to_string()
        } else {
            log.join("; ")
        };
        Error {
            fmu: self.name.clone(),
            call: format!("{}: {what}: {quoted}", self.name),
            variables: vec![],
            status: None,
            messages: log,
        }
    }

    /// fmi3UpdateDiscreteStates until no discrete state needs an update (Event Mode).
    fn update_discrete_states(&mut self) -> Result<()> {
        for _ in 0..MAX_UPDATES {
            let info = self.fmi3_update_discrete_states()?;
            let (need, terminate) = (info.new_discrete_states_needed, info.terminate_simulation);
            if terminate {
                return Err(self.refused("fmi3UpdateDiscreteStates set terminateSimulation".into()));
            }
            if !need {
                return Ok(());
            }
        }
        Err(self.refused(format!(
            "fmi3UpdateDiscreteStates still needs an update after {MAX_UPDATES} iterations"
        )))
    }

    fn enter_step_mode(&mut self) -> Result<()> {
        // SAFETY: a live instance.
        let st = unsafe { self.lib.binding.fmi3EnterStepMode(self.c) };
        self.call(st, "fmi3EnterStepMode", &[])
    }

    fn enter_event_mode(&mut self) -> Result<()> {
        // SAFETY: a live instance.
        let st = unsafe { self.lib.binding.fmi3EnterEventMode(self.c) };
        self.call(st, "fmi3EnterEventMode", &[])
    }

    /// What fmi3DoStep asked for beyond the step: termination and an early return (not
    /// allowed by this master) end the run; an event is handled in Event Mode (`4_2:154`).
    #[cold]
    #[inline(never)]
    fn after_step(
        &mut self,
        t: f64,
        h: f64,
        event: bool,
        terminate: bool,
        early: bool,
        last: f64,
    ) -> Result<()> {
        let call = format!("fmi3DoStep(t = {}, h = {})", fmt_g(t, 9), fmt_g(h, 6));
        if terminate {
            return Err(self.refused(format!("{call} set terminateSimulation")));
        }
        if early {
            return Err(self.refused(format!(
                "{call} returned early at t = {} although earlyReturnAllowed = false",
                fmt_g(last, 9)
            )));
        }
        if event {
            if !self.lib.event_mode_used() {
                return Err(self.refused(format!(
                    "{call} set eventHandlingNeeded although eventModeUsed = false"
                )));
            }
            self.enter_event_mode()?;
            self.update_discrete_states()?;
            self.enter_step_mode()?;
        }
        Ok(())
    }
}

impl Slave for Imported3<'_> {
    fn name(&self) -> &str {
        &self.name
    }

    fn variable(&self, name: &str) -> Option<(Vr, VarType)> {
        self.lib.var(name).ok().map(|v| (v.vr, v.ty))
    }

    fn variable_names(&self) -> Vec<&str> {
        self.lib
            .variables()
            .iter()
            .map(|v| v.name.as_str())
            .chain(self.lib.clocks().iter().map(|c| c.name.as_str()))
            .collect()
    }

    /// FMI 3.0 has no fmi3SetupExperiment: start and stop are kept for
    /// fmi3EnterInitializationMode.
    fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        if self.mode.get() != Mode::Instantiated {
            return Err(self.refused(
                "the experiment's start and stop are set before Initialization Mode only".into(),
            ));
        }
        self.start = start;
        self.stop = stop;
        Ok(())
    }

    fn enter_initialization_mode(&mut self) -> Result<()> {
        // SAFETY: a live instance.
        let st = unsafe {
            self.lib.binding.fmi3EnterInitializationMode(
                self.c,
                false,
                0.0,
                self.start,
                self.stop.is_some(),
                self.stop.unwrap_or(0.0),
            )
        };
        self.call(st, "fmi3EnterInitializationMode", &[])?;
        self.mode.set(Mode::Initialization);
        Ok(())
    }

    fn exit_initialization_mode(&mut self) -> Result<()> {
        // SAFETY: a live instance.
        let st = unsafe { self.lib.binding.fmi3ExitInitializationMode(self.c) };
        self.call(st, "fmi3ExitInitializationMode", &[])?;
        if self.me {
            // Model Exchange: Event Mode at the start time, whose event iteration the loop runs
            // (`2_3_common_states.adoc:432`).
            self.mode.set(Mode::ModelExchange);
            return Ok(());
        }
        // Step Mode, or with eventModeUsed Event Mode: the initial event, then Step Mode
        // (`2_3_common_states.adoc:424-437`).
        self.mode.set(Mode::Step);
        if self.lib.event_mode_used() {
            self.update_discrete_states()?;
            self.enter_step_mode()?;
        }
        Ok(())
    }

    get_set!(get_real, set_real, f64, fmi3GetFloat64, fmi3SetFloat64);
    get_set!(get_integer, set_integer, i32, fmi3GetInt32, fmi3SetInt32);
    // fmi3Boolean is C's bool: Rust's bool has its layout, so no conversion.
    get_set!(
        get_boolean,
        set_boolean,
        bool,
        fmi3GetBoolean,
        fmi3SetBoolean
    );

    fn get_real_output_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<()> {
        assert!(g.vrs.len() == orders.len() && orders.len() == out.len());
        if self.lib.binding.fmi3GetOutputDerivatives.is_err() {
            return Err(self.refused("the binary does not export fmi3GetOutputDerivatives".into()));
        }
        // SAFETY: the arrays have the lengths passed.
        let st = unsafe {
            self.lib.binding.fmi3GetOutputDerivatives(
                self.c,
                g.vrs.as_ptr(),
                g.vrs.len(),
                orders.as_ptr(),
                out.as_mut_ptr(),
                out.len(),
            )
        };
        self.call(st, "fmi3GetOutputDerivatives", &g.names[..1])
    }

    fn set_real_input_derivatives(
        &mut self,
        g: &Group,
        _orders: &[i32],
        _values: &[f64],
    ) -> Result<()> {
        Err(Error::master(format!(
            "{}: FMI 3.0 has no fmi3SetInputDerivatives, so the derivatives of '{}' cannot be \
             forwarded: use a held coupling (\"held\" or \"jacobi\")",
            self.name,
            g.names.first().map_or("", String::as_str)
        )))
    }

    #[inline]
    fn do_step(&mut self, t: f64, h: f64) -> Result<()> {
        if self.me {
            return Err(Error::master(format!(
                "{}: a Model Exchange instance has no fmi3DoStep",
                self.name
            )));
        }
        let (event, terminate, early, last) = self.fmi3_do_step(t, h)?;
        if event | terminate | early {
            return self.after_step(t, h, event, terminate, early, last);
        }
        Ok(())
    }

    fn input_clock(&self, name: &str) -> Result<Group> {
        self.clock(name, "input")
    }

    fn output_clock(&self, name: &str) -> Result<Group> {
        self.clock(name, "output")
    }

    /// fmi3DoStep; on eventHandlingNeeded Event Mode, fmi3GetClock(`clock`),
    /// fmi3UpdateDiscreteStates, fmi3EnterStepMode (`4_2:148`, `2_3:575`).
    fn do_step_ticked(&mut self, t: f64, h: f64, clock: &Group) -> Result<bool> {
        let (event, terminate, early, last) = self.fmi3_do_step(t, h)?;
        if terminate | early {
            self.after_step(t, h, event, terminate, early, last)?;
        }
        if !event {
            return Ok(false);
        }
        if !self.lib.event_mode_used() {
            return Err(self.refused(format!(
                "fmi3DoStep(t = {}, h = {}) set eventHandlingNeeded although eventModeUsed = false",
                fmt_g(t, 9),
                fmt_g(h, 6)
            )));
        }
        self.enter_event_mode()?;
        // Bytes, not Rust bools: an FMU may write any byte to an fmi3Clock (C's bool), and only
        // 0 and 1 are valid Rust bools. Any nonzero byte is an active clock.
        let mut active = vec![0u8; clock.vrs.len()];
        // SAFETY: the array has the length passed; fmi3Clock is one byte, as u8 is.
        let st = unsafe {
            self.lib.binding.fmi3GetClock(
                self.c,
                clock.vrs.as_ptr(),
                clock.vrs.len(),
                active.as_mut_ptr().cast::<b::fmi3Clock>(),
            )
        };
        self.call(st, "fmi3GetClock", &clock.names)?;
        self.update_discrete_states()?;
        self.enter_step_mode()?;
        Ok(active.iter().any(|&a| a != 0))
    }

    fn clock_event_with_inputs(&mut self, clock: &Group, g: &Group, values: &[f64]) -> Result<()> {
        self.enter_event_mode()?;
        self.set_real(g, values)?;
        self.set_clock_and_update(clock)
    }

    /// Event Mode at the current communication point, `clock` activated with fmi3SetClock, the
    /// discrete states updated, Step Mode again (`4_2:154`, `2_3:575`, `2_3:625`).
    fn clock_event(&mut self, clock: &Group) -> Result<()> {
        self.enter_event_mode()?;
        self.set_clock_and_update(clock)
    }
}

impl Imported3<'_> {
    /// One fmi3UpdateDiscreteStates, its out-arguments as FMI 2.0's event info.
    fn fmi3_update_discrete_states(&mut self) -> Result<fmi2_slave::EventInfo> {
        let (mut need, mut terminate, mut nominals, mut values, mut defined) =
            (false, false, false, false, false);
        let mut next = 0.0;
        // SAFETY: every pointer is to a local of the right type.
        let st = unsafe {
            self.lib.binding.fmi3UpdateDiscreteStates(
                self.c,
                &mut need,
                &mut terminate,
                &mut nominals,
                &mut values,
                &mut defined,
                &mut next,
            )
        };
        self.call(st, "fmi3UpdateDiscreteStates", &[])?;
        Ok(fmi2_slave::EventInfo {
            new_discrete_states_needed: need,
            terminate_simulation: terminate,
            nominals_of_continuous_states_changed: nominals,
            values_of_continuous_states_changed: values,
            next_event_time: defined.then_some(next),
        })
    }

    /// fmi3DoStep from `t` over `h`: (eventHandlingNeeded, terminateSimulation, earlyReturn,
    /// lastSuccessfulTime), a status above fmi3Warning an [`Error`].
    fn fmi3_do_step(&mut self, t: f64, h: f64) -> Result<(bool, bool, bool, f64)> {
        let (mut event, mut terminate, mut early) = (false, false, false);
        let mut last = 0.0;
        // SAFETY: every pointer is to a local of the right type.
        let st = unsafe {
            self.lib.binding.fmi3DoStep(
                self.c,
                t,
                h,
                self.no_set_prior,
                &mut event,
                &mut terminate,
                &mut early,
                &mut last,
            )
        };
        if st > b::fmi3Status_fmi3Warning {
            let call = format!("fmi3DoStep(t = {}, h = {})", fmt_g(t, 9), fmt_g(h, 6));
            return Err(self.error(st, &call, &[]));
        }
        Ok((event, terminate, early, last))
    }

    /// The clock `name` of `causality` ("input" or "output") as a group of one, else why not.
    fn clock(&self, name: &str, causality: &str) -> Result<Group> {
        match self.lib.clocks().iter().find(|c| c.name == name) {
            Some(c) if c.causality == causality => Ok(Group {
                vrs: vec![c.vr],
                names: vec![name.to_string()],
            }),
            Some(c) => Err(Error::master(format!(
                "{}: '{name}' is an {} clock, not an {causality} clock",
                self.name, c.causality
            ))),
            None if self.variable(name).is_some() => Err(Error::master(format!(
                "{}: '{name}' is not a clock",
                self.name
            ))),
            None => Err(self.no_variable(name)),
        }
    }

    /// In Event Mode: `clock` activated, the discrete states updated, Step Mode again.
    fn set_clock_and_update(&mut self, clock: &Group) -> Result<()> {
        let active = vec![true; clock.vrs.len()];
        // SAFETY: the arrays have the length passed.
        let st = unsafe {
            self.lib.binding.fmi3SetClock(
                self.c,
                clock.vrs.as_ptr(),
                clock.vrs.len(),
                active.as_ptr(),
            )
        };
        self.call(st, "fmi3SetClock", &clock.names)?;
        self.update_discrete_states()?;
        self.enter_step_mode()
    }
}

/// One Model Exchange call with an array argument of length n, the status checked.
macro_rules! me_array {
    ($self:ident, $f:ident, $ptr:expr, $n:expr) => {{
        // SAFETY: the array has the length passed.
        let st = unsafe { $self.lib.binding.$f($self.c, $ptr, $n) };
        $self.call(st, stringify!($f), &[])
    }};
}

/// FMI 3.0 Model Exchange for `cosim::MeLoop`, the calls of the FMI 2.0 importer's
/// (`super::imported`) under their FMI 3.0 names: fmi3GetContinuousStateDerivatives for
/// fmi2GetDerivatives, fmi3UpdateDiscreteStates (its out-arguments as fmi2EventInfo) for
/// fmi2NewDiscreteStates. The numbers of states and event indicators are the
/// modelDescription's `<ContinuousStateDerivative>`s and `<EventIndicator>`s.
impl cosim::MeSlave for Imported3<'_> {
    fn number_of_states(&self) -> usize {
        self.lib.model_exchange().map_or(0, |(nx, _)| nx)
    }

    fn number_of_event_indicators(&self) -> usize {
        self.lib.model_exchange().map_or(0, |(_, ni)| ni)
    }

    #[inline]
    fn set_time(&mut self, t: f64) -> Result<()> {
        // SAFETY: a live instance.
        let st = unsafe { self.lib.binding.fmi3SetTime(self.c, t) };
        self.call(st, "fmi3SetTime", &[])
    }

    #[inline]
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<()> {
        me_array!(self, fmi3SetContinuousStates, x.as_ptr(), x.len())
    }

    fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()> {
        me_array!(self, fmi3GetContinuousStates, x.as_mut_ptr(), x.len())
    }

    #[inline]
    fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()> {
        me_array!(
            self,
            fmi3GetContinuousStateDerivatives,
            dx.as_mut_ptr(),
            dx.len()
        )
    }

    fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<()> {
        me_array!(self, fmi3GetEventIndicators, z.as_mut_ptr(), z.len())
    }

    fn enter_event_mode(&mut self) -> Result<()> {
        Imported3::enter_event_mode(self)
    }

    fn new_discrete_states(&mut self) -> Result<fmi2_slave::EventInfo> {
        self.fmi3_update_discrete_states()
    }

    fn enter_continuous_time_mode(&mut self) -> Result<()> {
        // SAFETY: a live instance.
        let st = unsafe { self.lib.binding.fmi3EnterContinuousTimeMode(self.c) };
        self.call(st, "fmi3EnterContinuousTimeMode", &[])
    }

    fn completed_integrator_step(&mut self, no_set_prior: bool) -> Result<(bool, bool)> {
        let (mut enter, mut terminate) = (false, false);
        // SAFETY: every pointer is to a local of the right type.
        let st = unsafe {
            self.lib.binding.fmi3CompletedIntegratorStep(
                self.c,
                no_set_prior,
                &mut enter,
                &mut terminate,
            )
        };
        self.call(st, "fmi3CompletedIntegratorStep", &[])?;
        Ok((enter, terminate))
    }

    fn recent_messages(&self) -> Vec<String> {
        messages(&self.name)
    }
}
