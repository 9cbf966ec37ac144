//! The loop: the plant and the controller exchanging their signals at every communication
//! point, with the cycle event on the step that ends at each cycle boundary.
//!
//! Per macro step from t with the default [`Coupling::Derivatives`] (Gauss–Seidel, plant
//! first; no call outside the FMI 2.0 state machine):
//!
//! ```text
//! [event step only] plant.cycle = controller.cycle = I      (the step that ends at I·t_f)
//! plant.doStep(t, h)                       -> x, v, acc, i at t + h
//! controller.setReal(x, v, acc, i); controller.doStep(t, h)
//!                                          -> u, u', u'' at t + h
//! plant.setReal(u); plant.setRealInputDerivatives(u', u'')
//! ```
//!
//! [`Coupling::Held`] is the same without the derivatives; [`Coupling::Jacobi`] is what the
//! co-simulation engines do (libcosim, Ecos, fmpy's simulate_ssp): both FMUs step from the
//! values of t, u held over the step:
//!
//! ```text
//! [event step only] plant.cycle = controller.cycle = I
//! controller.setReal(x, v, acc, i at t)
//! plant.doStep(t, h); controller.doStep(t, h)
//! x, v, acc, i at t + h;  plant.setReal(u at t + h)
//! ```
//!
//! With [`Loop::plant_clock`] (FMI 3.0) the plant's boundary is its input clock
//! [`crate::CYCLE_RESET`] instead of its Int32 `cycle`: after the plant's event step, Event Mode
//! with the clock active ([`Slave::clock_event`]), then its outputs are read (the same reset at
//! the same point: the outputs of the `cycle` path, bit for bit). The controller keeps its
//! `cycle`.
//!
//! With [`Loop::use_clocks`] (FMI 3.0, all three FMUs) the boundary is a clock on both sides:
//! the cycle counter is stepped first, and its step that ends at a boundary returns
//! eventHandlingNeeded with its output clock [`crate::CYCLE_TICK`] active
//! ([`Slave::do_step_ticked`]); that tick raises the input clocks [`crate::CYCLE_RESET`] of the
//! plant and the controller after their steps (held order: the controller's Event Mode gets the
//! plant's reset state as its inputs first, [`Slave::clock_event_with_inputs`]); the Int32
//! `cycle` of neither is set. A tick off the loop's schedule (or a boundary without one) ends
//! the run with both times named. The same calls in the same order as `em_mes.loop`.
//!
//! Why the reset is raised for the step that ends at the boundary and why the derivatives
//! are forwarded: docs/design.md. Everything a caller wants beyond the exchange (recording,
//! an external tuner deciding the next gains) is a [`Hooks`] implementation.

use fmi2_slave::VarType;

use crate::slave::{Error, Group, Result, Slave};
use crate::{COUPLING, CYCLE, CYCLE_TIME, MEASURED, U};

/// The value references of the exchanged signals, resolved once.
#[derive(Clone, Debug)]
pub struct Signals {
    pub y_plant: Group,
    pub y_controller: Group,
    pub u_controller: Group,
    pub u_plant: Group,
    /// `u` twice: orders 1 and 2 of the derivatives.
    pub du_controller: Group,
    pub du_plant: Group,
    pub cycle_plant: Group,
    pub cycle_controller: Group,
}

const ORDERS: [i32; 2] = [1, 2];

/// What the master does with the controller's output u (the scenario's `coupling`): the same
/// concept as the controller's `coupling` parameter, whose code [`Coupling::code`] gives
/// (`fmu_controller::held::Coupling` also has the controller's automatic choice, code 4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Coupling {
    /// Plant first, the controller's output derivatives forwarded to the plant's input
    /// derivatives (the project's masters).
    #[default]
    Derivatives,
    /// Plant first, u held over the step.
    Held,
    /// Both FMUs step from the values of t, u held over the step (the engines).
    Jacobi,
}

impl Coupling {
    /// The controller's `coupling` parameter that matches this coupling of the master.
    pub fn code(self) -> i32 {
        match self {
            Coupling::Derivatives => 1,
            Coupling::Jacobi => 2,
            Coupling::Held => 3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Coupling::Derivatives => "derivatives",
            Coupling::Held => "held",
            Coupling::Jacobi => "jacobi",
        }
    }
}

impl Signals {
    pub(crate) fn resolve(plant: &impl Slave, controller: &impl Slave) -> Result<Signals> {
        use VarType::*;
        Ok(Signals {
            y_plant: plant.group(&MEASURED, Real)?,
            y_controller: controller.group(&MEASURED, Real)?,
            u_controller: controller.group(&[U], Real)?,
            u_plant: plant.group(&[U], Real)?,
            du_controller: controller.group(&[U, U], Real)?,
            du_plant: plant.group(&[U, U], Real)?,
            cycle_plant: plant.group(&[CYCLE], Integer)?,
            cycle_controller: controller.group(&[CYCLE], Integer)?,
        })
    }
}

/// Set parameters by name (before Initialization Mode); the names set, in order.
pub(crate) fn set_parameters<'a>(
    s: &mut impl Slave,
    parameters: impl IntoIterator<Item = (&'a str, &'a crate::Value)>,
) -> Result<Vec<&'a str>> {
    let mut names = Vec::new();
    for (name, value) in parameters {
        s.set_parameter(name, value)?;
        names.push(name);
    }
    Ok(names)
}

/// The number of steps of h in a cycle (round half to even, as Python's `round`), and the
/// check that h divides the cycle.
pub fn steps_per_cycle(cycle_time: f64, h: f64) -> Result<usize> {
    if !(h > 0.0 && h.is_finite()) {
        return Err(Error::master(format!("step_size {h} s must be positive")));
    }
    let steps = (cycle_time / h).round_ties_even();
    let a = steps * h;
    if steps < 1.0 || (a - cycle_time).abs() > 1e-9 * a.abs().max(cycle_time.abs()) {
        return Err(Error::master(format!(
            "step_size {} s does not divide cycle_time {} s",
            crate::py_repr(h),
            crate::py_repr(cycle_time)
        )));
    }
    Ok(steps as usize)
}

/// Communication points: t = t0 + (k − k0)·h for the k-th macro step since initialization
/// (one product, not a running sum, so both masters compute the same times).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Clock {
    pub h: f64,
    /// Macro steps per cycle.
    pub steps: usize,
    pub t0: f64,
    pub k0: u64,
    /// Macro steps done since initialization.
    pub k: u64,
}

impl Clock {
    pub fn now(&self) -> f64 {
        self.t0 + (self.k - self.k0) as f64 * self.h
    }
}

/// What the loop does between two communication points besides the exchange. Every method
/// has a default that does nothing.
pub trait Hooks<P: Slave, C: Slave> {
    /// Before the step that carries cycle `cycle`'s event: the last communication point
    /// before the reset, where an external tuner sets the next cycle's gains.
    fn before_event(&mut self, _lp: &mut Loop<P, C>, _cycle: usize) -> Result<()> {
        Ok(())
    }

    /// After macro step `k` (0-based within cycle `cycle`), which ended at `lp.clock.now()`;
    /// `lp.y` holds the plant outputs exchanged there.
    fn step_finished(&mut self, _lp: &mut Loop<P, C>, _cycle: usize, _k: usize) -> Result<()> {
        Ok(())
    }

    /// After the event step of cycle `cycle` (the controller has finished it: Q, new gains).
    fn cycle_finished(&mut self, _lp: &mut Loop<P, C>, _cycle: usize) -> Result<()> {
        Ok(())
    }
}

/// No hooks: the bare exchange.
pub struct NoHooks;

impl<P: Slave, C: Slave> Hooks<P, C> for NoHooks {}

/// Plant and controller, initialized, exchanging their signals.
pub struct Loop<P: Slave, C: Slave> {
    pub plant: P,
    pub controller: C,
    pub signals: Signals,
    pub cycle_time: f64,
    pub clock: Clock,
    /// Cycles completed.
    pub cycle: usize,
    /// What the master does with u.
    pub coupling: Coupling,
    /// The plant outputs at the last communication point.
    pub y: [f64; 4],
    /// The voltage the plant is driven with from the last communication point on.
    pub u: f64,
    /// Where the last macro step started; it ended at `step_start + clock.h` (the sum, as
    /// the masters have always dated their samples, not `clock.now()`).
    pub step_start: f64,
    /// The plant's input clock that carries the cycle boundary instead of its `cycle` (FMI
    /// 3.0; None: the Int32 `cycle`). Set with [`Loop::use_plant_clock`].
    pub plant_clock: Option<Group>,
    /// The clock path ([`Loop::use_clocks`]): the cycle counter (a slave of the controller's
    /// type: in the native master all three are FMI 3.0 imports), its output clock and the
    /// controller's input clock.
    pub counter: Option<ClockPath<C>>,
}

/// The cycle counter of the clock path and the clocks it drives.
pub struct ClockPath<C> {
    pub counter: C,
    pub tick: Group,
    pub controller_clock: Group,
}

impl<P: Slave, C: Slave> Loop<P, C> {
    /// Set up both instances (just instantiated), set their parameters, and initialize them
    /// with the initial exchange in Initialization Mode (plant outputs → controller inputs →
    /// controller u → plant u), where interleaving set and get is legal. The controller's
    /// `coupling` parameter is set to match the master's coupling unless
    /// `controller_parameters` name it (the FMU's default is 4, automatic); with a held
    /// coupling no derivatives are passed.
    pub fn initialize<'a>(
        mut plant: P,
        mut controller: C,
        plant_parameters: impl IntoIterator<Item = (&'a str, &'a crate::Value)>,
        controller_parameters: impl IntoIterator<Item = (&'a str, &'a crate::Value)>,
        h: f64,
        coupling: Coupling,
    ) -> Result<Loop<P, C>> {
        let signals = Signals::resolve(&plant, &controller)?;
        plant.setup_experiment(0.0, None)?;
        set_parameters(&mut plant, plant_parameters)?;
        plant.enter_initialization_mode()?;
        controller.setup_experiment(0.0, None)?;
        let given = set_parameters(&mut controller, controller_parameters)?;
        if !given.contains(&COUPLING) {
            let code = crate::Value::Number(coupling.code() as f64);
            controller.set_parameter(COUPLING, &code)?;
        }
        controller.enter_initialization_mode()?;
        let s = &signals;
        let mut y = [0.0; 4];
        plant.get_real(&s.y_plant, &mut y)?;
        controller.set_real(&s.y_controller, &y)?;
        let mut u = [0.0];
        controller.get_real(&s.u_controller, &mut u)?;
        plant.set_real(&s.u_plant, &u)?;
        plant.exit_initialization_mode()?;
        controller.exit_initialization_mode()?;
        let cycle_time = controller.real(CYCLE_TIME)?;
        if coupling == Coupling::Derivatives {
            let mut du = [0.0; 2];
            controller.get_real_output_derivatives(&s.du_controller, &ORDERS, &mut du)?;
            plant.set_real_input_derivatives(&s.du_plant, &ORDERS, &du)?;
        }
        let steps = steps_per_cycle(cycle_time, h)?;
        Ok(Loop {
            plant,
            controller,
            signals,
            cycle_time,
            clock: Clock {
                h,
                steps,
                t0: 0.0,
                k0: 0,
                k: 0,
            },
            cycle: 0,
            coupling,
            y,
            u: u[0],
            step_start: 0.0,
            plant_clock: None,
            counter: None,
        })
    }

    /// From now on the cycle boundary is a clock on both sides: `counter` (just instantiated)
    /// is initialized with the loop's cycle_time and stepped first in every macro step; the
    /// step in which its output clock `tick` ticks raises the input clock `reset` of the plant
    /// and of the controller (see the module).
    pub fn use_clocks(&mut self, mut counter: C, tick: &str, reset: &str) -> Result<()> {
        let tick = counter.output_clock(tick)?;
        let controller_clock = self.controller.input_clock(reset)?;
        self.use_plant_clock(reset)?;
        counter.setup_experiment(0.0, None)?;
        counter.set_parameter(CYCLE_TIME, &crate::Value::Number(self.cycle_time))?;
        counter.enter_initialization_mode()?;
        counter.exit_initialization_mode()?;
        self.counter = Some(ClockPath {
            counter,
            tick,
            controller_clock,
        });
        Ok(())
    }

    /// From now on the plant's cycle boundary is its input clock `name` (FMI 3.0), activated
    /// in Event Mode after the plant's event step, instead of its Int32 `cycle`.
    pub fn use_plant_clock(&mut self, name: &str) -> Result<()> {
        self.plant_clock = Some(self.plant.input_clock(name)?);
        Ok(())
    }

    /// Continue with communication step `h` from the current time.
    pub fn set_step_size(&mut self, h: f64) -> Result<()> {
        let steps = steps_per_cycle(self.cycle_time, h)?;
        let c = &mut self.clock;
        if h != c.h {
            c.t0 = c.now();
            c.k0 = c.k;
            c.h = h;
            c.steps = steps;
        }
        Ok(())
    }

    /// One macro step from the current communication point; `event` is the new value of
    /// both FMUs' `cycle` input when this step ends at a cycle boundary.
    #[inline]
    pub fn step(&mut self, event: Option<i32>) -> Result<()> {
        if self.counter.is_some() {
            return self.clock_step(event.is_some());
        }
        let s = &self.signals;
        let (t, h) = (self.clock.now(), self.clock.h);
        // The plant's boundary through its clock, raised after its step.
        let clock = if event.is_some() {
            self.plant_clock.as_ref()
        } else {
            None
        };
        if let Some(cycle) = event {
            if clock.is_none() {
                self.plant.set_integer(&s.cycle_plant, &[cycle])?;
            }
            self.controller.set_integer(&s.cycle_controller, &[cycle])?;
        }
        if self.coupling == Coupling::Jacobi {
            self.controller.set_real(&s.y_controller, &self.y)?;
            self.plant.do_step(t, h)?;
            if let Some(clock) = clock {
                self.plant.clock_event(clock)?;
            }
            self.controller.do_step(t, h)?;
            self.plant.get_real(&s.y_plant, &mut self.y)?;
        } else {
            self.plant.do_step(t, h)?;
            if let Some(clock) = clock {
                self.plant.clock_event(clock)?;
            }
            self.plant.get_real(&s.y_plant, &mut self.y)?;
            self.controller.set_real(&s.y_controller, &self.y)?;
            self.controller.do_step(t, h)?;
        }
        let mut u = [0.0];
        self.controller.get_real(&s.u_controller, &mut u)?;
        self.plant.set_real(&s.u_plant, &u)?;
        if self.coupling == Coupling::Derivatives {
            let mut du = [0.0; 2];
            self.controller
                .get_real_output_derivatives(&s.du_controller, &ORDERS, &mut du)?;
            self.plant
                .set_real_input_derivatives(&s.du_plant, &ORDERS, &du)?;
        }
        self.u = u[0];
        self.step_start = t;
        self.clock.k += 1;
        Ok(())
    }

    /// One macro step of the clock path (see the module); `boundary`: the loop's schedule
    /// ends a cycle with this step.
    fn clock_step(&mut self, boundary: bool) -> Result<()> {
        let (t, h) = (self.clock.now(), self.clock.h);
        let Some(cp) = self.counter.as_mut() else {
            return Err(Error::master(
                "the clock path without a counter".to_string(),
            ));
        };
        let tick = cp.counter.do_step_ticked(t, h, &cp.tick)?;
        if tick != boundary {
            let name = cp.counter.name().to_string();
            return Err(Error::master(if tick {
                format!(
                    "{name}: its output clock {} ticked at t = {} s, which is not a cycle boundary of the loop \
                     (cycle_time {} s, {} steps)",
                    cp.tick.names.join(", "),
                    t + h,
                    self.cycle_time,
                    self.clock.steps
                )
            } else {
                format!(
                    "{name}: its output clock {} did not tick at the cycle boundary t = {} s",
                    cp.tick.names.join(", "),
                    t + h
                )
            }));
        }
        let s = &self.signals;
        let reset = self
            .plant_clock
            .as_ref()
            .ok_or_else(|| Error::master("the clock path without the plant's clock".to_string()))?;
        let cp = self.counter.as_ref().expect("checked above");
        if self.coupling == Coupling::Jacobi {
            self.controller.set_real(&s.y_controller, &self.y)?;
            self.plant.do_step(t, h)?;
            self.controller.do_step(t, h)?;
            if tick {
                self.plant.clock_event(reset)?;
                self.controller.clock_event(&cp.controller_clock)?;
            }
            self.plant.get_real(&s.y_plant, &mut self.y)?;
        } else {
            self.plant.do_step(t, h)?;
            self.plant.get_real(&s.y_plant, &mut self.y)?;
            self.controller.set_real(&s.y_controller, &self.y)?;
            self.controller.do_step(t, h)?;
            if tick {
                self.plant.clock_event(reset)?;
                self.plant.get_real(&s.y_plant, &mut self.y)?;
                self.controller.clock_event_with_inputs(
                    &cp.controller_clock,
                    &s.y_controller,
                    &self.y,
                )?;
            }
        }
        let mut u = [0.0];
        self.controller.get_real(&s.u_controller, &mut u)?;
        self.plant.set_real(&s.u_plant, &u)?;
        self.u = u[0];
        self.step_start = t;
        self.clock.k += 1;
        Ok(())
    }

    /// One whole cycle: its steps, the last one carrying the event.
    pub fn run_cycle(&mut self, hooks: &mut impl Hooks<P, C>) -> Result<()> {
        let cycle = self.cycle + 1;
        let steps = self.clock.steps;
        for k in 0..steps {
            let event = k + 1 == steps;
            if event {
                hooks.before_event(self, cycle)?;
            }
            self.step(event.then_some(cycle as i32))?;
            hooks.step_finished(self, cycle, k)?;
        }
        self.cycle = cycle;
        hooks.cycle_finished(self, cycle)
    }

    /// `n` cycles.
    pub fn run_cycles(&mut self, n: usize, hooks: &mut impl Hooks<P, C>) -> Result<()> {
        for _ in 0..n {
            self.run_cycle(hooks)?;
        }
        Ok(())
    }
}
