//! One instance of an imported FMU, driven through the raw `fmi2` binding: the [`Slave`] of
//! the native master. Every status above fmi2Warning becomes an [`Error`] naming the instance,
//! the call, the variables and the last messages the FMU logged. Not `Send`: create each
//! instance on the thread that uses it.

use std::marker::PhantomData;

use cosim::{fmt_g, Error, Group, Result, Slave};
use fmi::fmi2::binding as b;
use fmi2_slave::{VarType, Vr};

use super::library::FmuLib;
use super::messages::messages;

/// A saved FMU state (fmi2GetFMUstate), owned by its instance and freed with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StateId(usize);

pub struct Imported<'a> {
    pub(crate) lib: &'a FmuLib,
    pub name: String,
    pub(crate) c: b::fmi2Component,
    pub(crate) _callbacks: Box<b::fmi2CallbackFunctions>,
    pub(crate) stepping: bool,
    pub(crate) states: Vec<b::fmi2FMUstate>,
    /// The noSetFMUStatePriorToCurrentPoint argument of fmi2DoStep: true unless states are
    /// restored later (branch mode).
    pub no_set_prior: bool,
    pub(crate) _not_send: PhantomData<*mut ()>,
}

impl Drop for Imported<'_> {
    fn drop(&mut self) {
        // SAFETY: the component and the states came from this library and are freed once.
        unsafe {
            if self.stepping {
                self.lib.binding.fmi2Terminate(self.c);
            }
            for s in &mut self.states {
                self.lib.binding.fmi2FreeFMUstate(self.c, s);
            }
            self.lib.binding.fmi2FreeInstance(self.c);
        }
    }
}

/// fmi2GetXXX / fmi2SetXXX for one C type: one call, the status checked with the names.
macro_rules! get_set {
    ($get:ident, $set:ident, $t:ty, $fget:ident, $fset:ident) => {
        #[inline]
        fn $get(&mut self, g: &Group, out: &mut [$t]) -> Result<()> {
            assert_eq!(g.vrs.len(), out.len());
            let st = unsafe {
                self.lib
                    .binding
                    .$fget(self.c, g.vrs.as_ptr(), g.vrs.len(), out.as_mut_ptr())
            };
            self.check(st, stringify!($fget), &g.names)
        }

        #[inline]
        fn $set(&mut self, g: &Group, values: &[$t]) -> Result<()> {
            assert_eq!(g.vrs.len(), values.len());
            let st = unsafe {
                self.lib
                    .binding
                    .$fset(self.c, g.vrs.as_ptr(), g.vrs.len(), values.as_ptr())
            };
            self.check(st, stringify!($fset), &g.names)
        }
    };
}

/// At most this many Booleans are converted on the stack per call (more would need a copy).
const BOOLEANS: usize = 16;

impl Imported<'_> {
    pub fn lib(&self) -> &FmuLib {
        self.lib
    }

    #[cold]
    #[inline(never)]
    fn error(&self, status: b::fmi2Status, call: &str, variables: &[String]) -> Error {
        Error {
            fmu: self.name.clone(),
            call: call.to_string(),
            variables: variables.to_vec(),
            status: Some(status),
            messages: messages(&self.name),
        }
    }

    #[inline(always)]
    fn check(&self, status: b::fmi2Status, call: &str, variables: &[String]) -> Result<()> {
        if status > b::fmi2Status_fmi2Warning {
            Err(self.error(status, call, variables))
        } else {
            Ok(())
        }
    }

    /// fmi2GetFMUstate into a new state owned by this instance.
    pub fn get_fmu_state(&mut self) -> Result<StateId> {
        if !self.lib.can_get_and_set_fmu_state {
            return Err(format!(
                "{}: the FMU does not declare canGetAndSetFMUstate",
                self.name
            )
            .into());
        }
        let mut s: b::fmi2FMUstate = std::ptr::null_mut();
        let st = unsafe { self.lib.binding.fmi2GetFMUstate(self.c, &mut s) };
        self.check(st, "fmi2GetFMUstate", &[])?;
        if s.is_null() {
            return Err(format!("{}: fmi2GetFMUstate returned a null state", self.name).into());
        }
        self.states.push(s);
        Ok(StateId(self.states.len() - 1))
    }

    /// fmi2SetFMUstate from a state this instance saved.
    pub fn set_fmu_state(&mut self, id: StateId) -> Result<()> {
        let s = *self
            .states
            .get(id.0)
            .ok_or_else(|| format!("{}: no saved FMU state {}", self.name, id.0))?;
        let st = unsafe { self.lib.binding.fmi2SetFMUstate(self.c, s) };
        self.check(st, "fmi2SetFMUstate", &[])
    }
}

impl Slave for Imported<'_> {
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
            .collect()
    }

    fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<()> {
        let st = unsafe {
            self.lib.binding.fmi2SetupExperiment(
                self.c,
                0,
                0.0,
                start,
                stop.is_some() as b::fmi2Boolean,
                stop.unwrap_or(0.0),
            )
        };
        self.check(st, "fmi2SetupExperiment", &[])
    }

    fn enter_initialization_mode(&mut self) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2EnterInitializationMode(self.c) };
        self.check(st, "fmi2EnterInitializationMode", &[])
    }

    fn exit_initialization_mode(&mut self) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2ExitInitializationMode(self.c) };
        self.check(st, "fmi2ExitInitializationMode", &[])?;
        self.stepping = true;
        Ok(())
    }

    get_set!(get_real, set_real, f64, fmi2GetReal, fmi2SetReal);
    get_set!(
        get_integer,
        set_integer,
        i32,
        fmi2GetInteger,
        fmi2SetInteger
    );

    fn get_boolean(&mut self, g: &Group, out: &mut [bool]) -> Result<()> {
        assert_eq!(g.vrs.len(), out.len());
        for (vrs, out) in g.vrs.chunks(BOOLEANS).zip(out.chunks_mut(BOOLEANS)) {
            let mut raw = [0 as b::fmi2Boolean; BOOLEANS];
            let st = unsafe {
                self.lib
                    .binding
                    .fmi2GetBoolean(self.c, vrs.as_ptr(), vrs.len(), raw.as_mut_ptr())
            };
            self.check(st, "fmi2GetBoolean", &g.names)?;
            for (o, r) in out.iter_mut().zip(raw) {
                *o = r != 0;
            }
        }
        Ok(())
    }

    fn set_boolean(&mut self, g: &Group, values: &[bool]) -> Result<()> {
        assert!(g.vrs.len() == values.len() && values.len() <= BOOLEANS);
        let mut raw = [0 as b::fmi2Boolean; BOOLEANS];
        for (r, &x) in raw.iter_mut().zip(values) {
            *r = x as b::fmi2Boolean;
        }
        let st = unsafe {
            self.lib
                .binding
                .fmi2SetBoolean(self.c, g.vrs.as_ptr(), g.vrs.len(), raw.as_ptr())
        };
        self.check(st, "fmi2SetBoolean", &g.names)
    }

    #[inline]
    fn set_real_input_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        values: &[f64],
    ) -> Result<()> {
        assert!(g.vrs.len() == orders.len() && orders.len() == values.len());
        let st = unsafe {
            self.lib.binding.fmi2SetRealInputDerivatives(
                self.c,
                g.vrs.as_ptr(),
                g.vrs.len(),
                orders.as_ptr(),
                values.as_ptr(),
            )
        };
        self.check(st, "fmi2SetRealInputDerivatives", &g.names[..1])
    }

    #[inline]
    fn get_real_output_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<()> {
        assert!(g.vrs.len() == orders.len() && orders.len() == out.len());
        let st = unsafe {
            self.lib.binding.fmi2GetRealOutputDerivatives(
                self.c,
                g.vrs.as_ptr(),
                g.vrs.len(),
                orders.as_ptr(),
                out.as_mut_ptr(),
            )
        };
        self.check(st, "fmi2GetRealOutputDerivatives", &g.names[..1])
    }

    #[inline]
    fn do_step(&mut self, t: f64, h: f64) -> Result<()> {
        let st = unsafe {
            self.lib
                .binding
                .fmi2DoStep(self.c, t, h, self.no_set_prior as b::fmi2Boolean)
        };
        if st > b::fmi2Status_fmi2Warning {
            let call = format!("fmi2DoStep(t = {}, h = {})", fmt_g(t, 9), fmt_g(h, 6));
            return Err(self.error(st, &call, &[]));
        }
        Ok(())
    }
}

/// One call with an array argument of length n, the status checked.
macro_rules! me_array {
    ($self:ident, $f:ident, $ptr:expr, $n:expr) => {{
        let st = unsafe { $self.lib.binding.$f($self.c, $ptr, $n) };
        $self.check(st, stringify!($f), &[])
    }};
}

impl cosim::MeSlave for Imported<'_> {
    fn number_of_states(&self) -> usize {
        self.lib.model_exchange.map_or(0, |(nx, _)| nx)
    }

    fn number_of_event_indicators(&self) -> usize {
        self.lib.model_exchange.map_or(0, |(_, ni)| ni)
    }

    #[inline]
    fn set_time(&mut self, t: f64) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2SetTime(self.c, t) };
        self.check(st, "fmi2SetTime", &[])
    }

    #[inline]
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<()> {
        me_array!(self, fmi2SetContinuousStates, x.as_ptr(), x.len())
    }

    fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()> {
        me_array!(self, fmi2GetContinuousStates, x.as_mut_ptr(), x.len())
    }

    #[inline]
    fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()> {
        me_array!(self, fmi2GetDerivatives, dx.as_mut_ptr(), dx.len())
    }

    fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<()> {
        me_array!(self, fmi2GetEventIndicators, z.as_mut_ptr(), z.len())
    }

    fn enter_event_mode(&mut self) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2EnterEventMode(self.c) };
        self.check(st, "fmi2EnterEventMode", &[])
    }

    fn new_discrete_states(&mut self) -> Result<fmi2_slave::EventInfo> {
        let mut e = b::fmi2EventInfo {
            newDiscreteStatesNeeded: 0,
            terminateSimulation: 0,
            nominalsOfContinuousStatesChanged: 0,
            valuesOfContinuousStatesChanged: 0,
            nextEventTimeDefined: 0,
            nextEventTime: 0.0,
        };
        let st = unsafe { self.lib.binding.fmi2NewDiscreteStates(self.c, &mut e) };
        self.check(st, "fmi2NewDiscreteStates", &[])?;
        Ok(fmi2_slave::EventInfo {
            new_discrete_states_needed: e.newDiscreteStatesNeeded != 0,
            terminate_simulation: e.terminateSimulation != 0,
            nominals_of_continuous_states_changed: e.nominalsOfContinuousStatesChanged != 0,
            values_of_continuous_states_changed: e.valuesOfContinuousStatesChanged != 0,
            next_event_time: (e.nextEventTimeDefined != 0).then_some(e.nextEventTime),
        })
    }

    fn enter_continuous_time_mode(&mut self) -> Result<()> {
        let st = unsafe { self.lib.binding.fmi2EnterContinuousTimeMode(self.c) };
        self.check(st, "fmi2EnterContinuousTimeMode", &[])
    }

    fn completed_integrator_step(&mut self, no_set_prior: bool) -> Result<(bool, bool)> {
        let (mut enter, mut terminate) = (0, 0);
        let st = unsafe {
            self.lib.binding.fmi2CompletedIntegratorStep(
                self.c,
                no_set_prior as b::fmi2Boolean,
                &mut enter,
                &mut terminate,
            )
        };
        self.check(st, "fmi2CompletedIntegratorStep", &[])?;
        Ok((enter != 0, terminate != 0))
    }

    fn recent_messages(&self) -> Vec<String> {
        messages(&self.name)
    }
}
