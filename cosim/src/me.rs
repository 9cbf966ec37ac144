//! The Model Exchange loop: the plant and the controller as FMI 2.0 Model Exchange FMUs, their
//! continuous states integrated together by one error-controlled solver (ode_solvers' DOP853,
//! the monolithic reference's integrator, at the reference's tolerances by default), the
//! controller's cycle end a time event, state and step events handled as FMI 2.0.5 §3.2.2
//! describes. No communication step.
//!
//! Per right-hand-side evaluation at (t, x) in Continuous-Time Mode:
//!
//! ```text
//! plant.setTime(t); controller.setTime(t)
//! plant.setContinuousStates(x, v, i); controller.setContinuousStates(cost_integral)
//! plant.getReal(x, v, acc, i) -> controller.setReal(x, v, acc, i)
//! controller.getReal(u)       -> plant.setReal(u)     (u is a direct feedthrough)
//! plant.getDerivatives; controller.getDerivatives
//! ```
//!
//! After every accepted step, before it is committed: the plant's event indicators. A change of
//! domain is a state event, located by bisection on states integrated again from the step's
//! start (the interpolant only where that integration fails), with the inputs set there. A
//! derivative the FMU refused (fmi2Discard) inside a step makes the solver reject the step and
//! retry a third of it; refused at the accepted point it ends the run. Then the trace samples
//! due, the inputs at the point and fmi2CompletedIntegratorStep on both (enterEventMode: a step
//! event; at the cycle end it is the time event's). The solver integrates at most to the
//! earliest announced nextEventTime, re-read after every event (an event makes an earlier
//! announcement obsolete). At the controller's announced time (its cycle end t_start + t_f):
//! fmi2EnterEventMode on both, the new `cycle` to both, and the event iteration
//! (fmi2NewDiscreteStates on both, outputs passed on where they changed, since every set in
//! Event Mode asks for another round) until neither FMU needs another, then Continuous-Time
//! Mode with the states read back (the plant's reset, the controller's restarted cost
//! integral). Another FMU's time event is an event without a new `cycle`.
//!
//! The solver's state is (x, v, i, cost_integral, τ) with τ = t − t_segment_start integrated
//! as a state (τ' = 1), as the monolithic reference does: ode_solvers 0.6's DOP853 evaluates
//! its 12th stage with the wrong node c12 = 0, which makes it first order in an explicit time
//! argument; every explicit Runge–Kutta method integrates τ' = 1 exactly, so each stage's time
//! is its correct node (see `fmu_controller::continuous`).

use std::cell::RefCell;

use fmi2_slave::EventInfo;
use ode_solvers::{Dop853, OutputType, System, Vector5};

use crate::coupled::{set_parameters, Signals};
use crate::records::Recorder;
use crate::slave::{Error, Result, Slave};
use crate::{fmt_g, CYCLE_TIME};

/// What the Model Exchange loop needs of an FMU instance beyond [`Slave`]: the FMI 2.0 Model
/// Exchange calls, each returning an [`Error`] that names the instance and the call when the
/// FMU answers with a status above fmi2Warning.
pub trait MeSlave: Slave {
    /// numberOfContinuousStates of the modelDescription.
    fn number_of_states(&self) -> usize;
    /// numberOfEventIndicators of the modelDescription.
    fn number_of_event_indicators(&self) -> usize;
    fn set_time(&mut self, t: f64) -> Result<()>;
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<()>;
    fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()>;
    fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()>;
    fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<()>;
    fn enter_event_mode(&mut self) -> Result<()>;
    fn new_discrete_states(&mut self) -> Result<EventInfo>;
    fn enter_continuous_time_mode(&mut self) -> Result<()>;
    /// fmi2CompletedIntegratorStep: (enterEventMode, terminateSimulation).
    fn completed_integrator_step(&mut self, no_set_prior: bool) -> Result<(bool, bool)>;
    /// The last messages the instance logged, for the error of a terminated simulation.
    fn recent_messages(&self) -> Vec<String>;
}

/// The solver's tolerances (defaults: the monolithic reference's, `monolithic::Options`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MeOptions {
    pub rtol: f64,
    pub atol: f64,
    /// The solver's largest step [s] (the reference's: 1e-3).
    pub max_step: f64,
}

impl Default for MeOptions {
    fn default() -> Self {
        MeOptions {
            rtol: 1e-11,
            atol: 1e-14,
            max_step: 1e-3,
        }
    }
}

/// What the solver did so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct MeStats {
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    /// The solvers' right-hand-side evaluations (each sets both FMUs' time and states and
    /// passes the outputs on, unless they already hold that point), event location and trace
    /// samples included.
    pub evaluations: u64,
    pub time_events: u64,
    pub state_events: u64,
    pub step_events: u64,
}

/// The plant's states (x, v, i) and the controller's (cost_integral): the solver's first four
/// components; the fifth is τ.
const PLANT_STATES: usize = 3;
const CONTROLLER_STATES: usize = 1;
type Y = Vector5<f64>;

/// At most this many rounds of fmi2NewDiscreteStates per event.
pub const MAX_EVENT_ITERATIONS: usize = 20;
/// Solver steps allowed per segment of integration (a bound, not a tuning).
const MAX_STEPS: u32 = 50_000_000;
/// fmi2Discard's status code.
const DISCARD: u32 = 2;
/// At most this many state, step and time events in one cycle (a chattering model is an
/// error, not an endless loop).
pub const MAX_EVENTS_PER_CYCLE: usize = 10_000;

/// Plant and controller as Model Exchange, initialized and in Continuous-Time Mode.
pub struct MeLoop<P: MeSlave, C: MeSlave> {
    pub plant: P,
    pub controller: C,
    signals: Signals,
    pub cycle_time: f64,
    pub options: MeOptions,
    /// The current time.
    pub t: f64,
    /// Cycles completed.
    pub cycle: usize,
    pub stats: MeStats,
    /// The continuous states at `t`: the plant's, then the controller's.
    pub x: [f64; 4],
    /// The plant outputs last passed to the controller, and the u last passed to the plant.
    pub y: [f64; 4],
    pub u: f64,
    /// The earliest next event time the FMUs announced, and the controller's (its cycle end:
    /// the time event that carries the new `cycle`).
    pub next_event: Option<f64>,
    controller_event: Option<f64>,
    /// The plant's event indicators at the last accepted point, and the buffer the next
    /// point's are read into.
    z: Vec<f64>,
    z_new: Vec<f64>,
    /// The (t, state) the FMUs were last set to, and whether the outputs were passed on
    /// there: a repeated evaluation is skipped.
    placed: Option<(f64, Y)>,
    exchanged: bool,
    /// The first error of an evaluation inside the solver (which cannot return one).
    failed: Option<Error>,
    /// The last fmi2Discard of an evaluation (the solver retried with a shorter step).
    discarded: Option<Error>,
    /// Records cycles.csv, and trace rows every `record_dt` seconds from each cycle's start
    /// (the instants of a co-simulation's trace with `record_every` macro steps of h:
    /// `record_dt` = record_every·h), the cycle end excluded, in the cycles the recorder
    /// records. A sample between two accepted steps is integrated from the step's start by
    /// the same solver (about 15 evaluations each, in recorded cycles only) with the FMUs
    /// evaluated there.
    pub recorder: Option<Recorder>,
    pub record_dt: Option<f64>,
    /// The current cycle's start and the index of its next trace sample.
    cycle_start: f64,
    next_sample: usize,
}

impl<P: MeSlave, C: MeSlave> MeLoop<P, C> {
    /// Set up both instances (just instantiated as Model Exchange), set their parameters,
    /// initialize them with the initial exchange, run the initial event iteration and enter
    /// Continuous-Time Mode.
    pub fn initialize<'a>(
        mut plant: P,
        mut controller: C,
        plant_parameters: impl IntoIterator<Item = (&'a str, &'a crate::Value)>,
        controller_parameters: impl IntoIterator<Item = (&'a str, &'a crate::Value)>,
        options: MeOptions,
    ) -> Result<MeLoop<P, C>> {
        let (np, nc) = (plant.number_of_states(), controller.number_of_states());
        if (np, nc) != (PLANT_STATES, CONTROLLER_STATES) {
            return Err(Error::master(format!(
                "the Model Exchange loop integrates the plant's {PLANT_STATES} states and the controller's \
                 {CONTROLLER_STATES}; {} has {np} and {} has {nc}",
                plant.name(),
                controller.name()
            )));
        }
        if !(options.rtol > 0.0 && options.atol > 0.0 && options.max_step > 0.0) {
            return Err(Error::master(format!(
                "the solver's rtol ({}), atol ({}) and largest step ({}) must be positive",
                options.rtol, options.atol, options.max_step
            )));
        }
        let signals = Signals::resolve(&plant, &controller)?;
        plant.setup_experiment(0.0, None)?;
        set_parameters(&mut plant, plant_parameters)?;
        plant.enter_initialization_mode()?;
        controller.setup_experiment(0.0, None)?;
        set_parameters(&mut controller, controller_parameters)?;
        controller.enter_initialization_mode()?;
        let z = vec![0.0; plant.number_of_event_indicators()];
        let mut lp = MeLoop {
            plant,
            controller,
            signals,
            cycle_time: f64::NAN,
            options,
            t: 0.0,
            cycle: 0,
            stats: MeStats::default(),
            x: [0.0; 4],
            y: [f64::NAN; 4],
            u: f64::NAN,
            next_event: None,
            controller_event: None,
            z_new: z.clone(),
            z,
            placed: None,
            exchanged: false,
            failed: None,
            discarded: None,
            recorder: None,
            record_dt: None,
            cycle_start: 0.0,
            next_sample: 1,
        };
        lp.exchange(false)?;
        lp.plant.exit_initialization_mode()?;
        lp.controller.exit_initialization_mode()?;
        lp.cycle_time = lp.controller.real(CYCLE_TIME)?;
        // Both are in Event Mode now (FMI 2.0.5 §3.2.3).
        lp.event_iteration(None)?;
        Ok(lp)
    }

    /// The plant's outputs to the controller, the controller's u to the plant. With
    /// `only_changed` (Event Mode, where every set calls for another fmi2NewDiscreteStates) a
    /// value equal to the last one passed is not set again. Whether anything was set.
    fn exchange(&mut self, only_changed: bool) -> Result<bool> {
        let s = &self.signals;
        let mut y = [0.0; 4];
        self.plant.get_real(&s.y_plant, &mut y)?;
        let mut set = false;
        if !only_changed || y != self.y {
            self.controller.set_real(&s.y_controller, &y)?;
            self.y = y;
            set = true;
        }
        let mut u = [0.0];
        self.controller.get_real(&s.u_controller, &mut u)?;
        if !only_changed || u[0] != self.u {
            self.plant.set_real(&s.u_plant, &u)?;
            self.u = u[0];
            set = true;
        }
        Ok(set)
    }

    /// Both FMUs at time t with the states y (no exchange).
    fn place(&mut self, t: f64, y: &Y) -> Result<()> {
        if self.placed == Some((t, *y)) {
            return Ok(());
        }
        self.placed = None;
        self.exchanged = false;
        self.plant.set_time(t)?;
        self.controller.set_time(t)?;
        self.plant
            .set_continuous_states(&y.as_slice()[..PLANT_STATES])?;
        self.controller
            .set_continuous_states(&y.as_slice()[PLANT_STATES..PLANT_STATES + CONTROLLER_STATES])?;
        self.placed = Some((t, *y));
        Ok(())
    }

    /// Both FMUs at (t, y): time, states, the exchange.
    fn evaluate(&mut self, t: f64, y: &Y) -> Result<()> {
        self.place(t, y)?;
        if !self.exchanged {
            self.exchange(false)?;
            self.exchanged = true;
        }
        Ok(())
    }

    /// The derivatives at (t, y) (τ' = 1).
    fn derivatives(&mut self, t: f64, y: &Y) -> Result<Y> {
        self.evaluate(t, y)?;
        let mut d = [0.0; 5];
        self.plant.get_derivatives(&mut d[..PLANT_STATES])?;
        self.controller
            .get_derivatives(&mut d[PLANT_STATES..PLANT_STATES + CONTROLLER_STATES])?;
        d[4] = 1.0;
        Ok(Y::from(d))
    }

    fn indicators(&mut self, z: &mut [f64]) -> Result<()> {
        if z.is_empty() {
            return Ok(());
        }
        self.plant.get_event_indicators(z)
    }

    fn solver_state(&self) -> Y {
        let x = self.x;
        Y::new(x[0], x[1], x[2], x[3], 0.0)
    }

    /// The event iteration at the current time, both FMUs in Event Mode: the new `cycle` to
    /// both (a cycle boundary), fmi2NewDiscreteStates on both and the outputs passed on where
    /// they changed, until neither needs another round; then Continuous-Time Mode and the
    /// states, the event indicators and the next event time read back.
    fn event_iteration(&mut self, cycle: Option<i32>) -> Result<()> {
        if let Some(c) = cycle {
            let s = &self.signals;
            self.plant.set_integer(&s.cycle_plant, &[c])?;
            self.controller.set_integer(&s.cycle_controller, &[c])?;
        }
        let mut converged = false;
        for _ in 0..MAX_EVENT_ITERATIONS {
            let p = self.plant.new_discrete_states()?;
            let c = self.controller.new_discrete_states()?;
            const NDS: &str = "fmi2NewDiscreteStates";
            if p.terminate_simulation {
                return Err(terminated(&self.plant, NDS, self.t));
            }
            if c.terminate_simulation {
                return Err(terminated(&self.controller, NDS, self.t));
            }
            // The last answer is in force; an event makes an earlier announcement obsolete
            // (FMI 2.0.5 §3.2.2).
            self.controller_event = c.next_event_time;
            self.next_event = [p.next_event_time, c.next_event_time]
                .into_iter()
                .flatten()
                .reduce(f64::min);
            let set = self.exchange(true)?;
            if !set && !p.new_discrete_states_needed && !c.new_discrete_states_needed {
                converged = true;
                break;
            }
        }
        if !converged {
            return Err(Error::master(format!(
                "the event iteration at t = {} did not converge in {MAX_EVENT_ITERATIONS} rounds",
                fmt_g(self.t, 12)
            )));
        }
        self.plant.enter_continuous_time_mode()?;
        self.controller.enter_continuous_time_mode()?;
        let mut x = [0.0; 4];
        self.plant.get_continuous_states(&mut x[..PLANT_STATES])?;
        self.controller
            .get_continuous_states(&mut x[PLANT_STATES..])?;
        self.x = x;
        self.placed = None;
        let mut z = std::mem::take(&mut self.z);
        let r = self.indicators(&mut z);
        self.z = z;
        r
    }

    /// Integrate from the current time towards `t_end` (the next announced event). Returns
    /// `true` when `t_end` is reached (the FMUs hold (t_end, x(t_end)) with the inputs passed
    /// on; an event there is the caller's), `false` after a state or step event before it was
    /// handled (the FMUs may have announced a new next event time).
    fn advance_to(&mut self, t_end: f64) -> Result<bool> {
        let y0 = self.solver_state();
        let t0 = self.t;
        // The derivative at the start, for the interpolant of a state event in the first step.
        let d0 = self.derivatives(t0, &y0)?;
        let mut seg = Segment {
            lp: RefCell::new(self),
            t0,
            t_end,
            probe: false,
            prev: (t0, y0, d0),
            stop: None,
        };
        let (y_end, stop) = seg.run(y0)?;
        match stop {
            None => {
                self.t = t_end;
                self.x = [y_end[0], y_end[1], y_end[2], y_end[3]];
                let y = Y::new(y_end[0], y_end[1], y_end[2], y_end[3], t_end - t0);
                self.evaluate(t_end, &y)?;
                Ok(true)
            }
            Some(Stop::StepEvent(t, y)) => {
                self.stats.step_events += 1;
                self.event_at(t, &y)?;
                Ok(false)
            }
            Some(Stop::StateEvent { before, after }) => {
                self.stats.state_events += 1;
                let (t, y) = self.locate(&before, &after)?;
                // The trace up to the event, from the step that crossed (the solution before it).
                self.sample_until(&before, &after, t)?;
                self.t = t;
                // The inputs at the event (FMI 2.0.5 §3.2.2: valid, accepted values), except
                // where the plant refuses its outputs past the crossing (the gap closed): its
                // fmi2NewDiscreteStates then says why it ends the run.
                match self.evaluate(t, &y) {
                    Err(e) if e.status == Some(DISCARD) => self.place(t, &y)?,
                    r => r?,
                }
                self.completed(true)?;
                self.event_at(t, &y)?;
                Ok(false)
            }
        }
    }

    /// An event at (t, y) that is not a cycle boundary.
    fn event_at(&mut self, t: f64, y: &Y) -> Result<()> {
        self.t = t;
        self.x = [y[0], y[1], y[2], y[3]];
        self.plant.enter_event_mode()?;
        self.controller.enter_event_mode()?;
        self.event_iteration(None)
    }

    /// fmi2CompletedIntegratorStep on both; enterEventMode of either; an error naming the FMU
    /// that asked to end the simulation, with what it logged.
    fn completed(&mut self, no_set_prior: bool) -> Result<bool> {
        const CALL: &str = "fmi2CompletedIntegratorStep";
        let (e1, t1) = self.plant.completed_integrator_step(no_set_prior)?;
        if t1 {
            return Err(terminated(&self.plant, CALL, self.t));
        }
        let (e2, t2) = self.controller.completed_integrator_step(no_set_prior)?;
        if t2 {
            return Err(terminated(&self.controller, CALL, self.t));
        }
        Ok(e1 || e2)
    }

    /// The state event between two accepted points (an indicator changed its domain, z > 0 to
    /// z ≤ 0 or back): bisection in time to 1e-13 relative, each midpoint's state integrated
    /// from the step's start by DOP853 at the loop's tolerance (events are rare: a few hundred
    /// evaluations each), so that the event time and the state the run continues from are the
    /// solver's accuracy. Only time, states and indicators are set at the midpoints. Where such
    /// an integration fails (the plant refuses its derivatives past the crossing, the gap
    /// closed) the bisection runs on the step's cubic Hermite interpolant instead (quadratic
    /// when the derivative at the end was refused). Returns the first point found past the
    /// crossing.
    fn locate(&mut self, before: &Point, after: &Point) -> Result<(f64, Y)> {
        let (t0, y0, _) = *before;
        let (t1, y1, _) = *after;
        let mut z0 = vec![0.0; self.z.len()];
        self.place(t0, &y0)?;
        self.indicators(&mut z0)?;
        match self.bisect(before, after, &z0, true)? {
            Some(found) => Ok(found),
            None => Ok(self.bisect(before, after, &z0, false)?.unwrap_or((t1, y1))),
        }
    }

    /// The bisection of [`Self::locate`], on integrated states (`integrate`, None if one of the
    /// integrations fails) or on the interpolant.
    fn bisect(
        &mut self,
        before: &Point,
        after: &Point,
        z0: &[f64],
        integrate: bool,
    ) -> Result<Option<(f64, Y)>> {
        let (t0, y0, _) = *before;
        let (t1, y1, _) = *after;
        let mut z = z0.to_vec();
        let (mut a, mut b, mut y_b) = (t0, t1, y1);
        for _ in 0..200 {
            if b - a <= 1e-13 * t1.abs().max(1.0) {
                break;
            }
            let m = 0.5 * (a + b);
            let ym = if integrate {
                let Some(y) = self.integrate_from(t0, &y0, m) else {
                    return Ok(None);
                };
                y
            } else {
                hermite(before, after, m)
            };
            self.place(m, &ym)?;
            self.indicators(&mut z)?;
            if crossed(z0, &z) {
                (b, y_b) = (m, ym);
            } else {
                a = m;
            }
        }
        Ok(Some((b, y_b)))
    }

    /// The state at `t` integrated from (t0, y0) (a point at or after the last committed one)
    /// by DOP853 at the loop's tolerance, calling nothing after its steps; None if it fails.
    fn integrate_from(&mut self, t0: f64, y0: &Y, t: f64) -> Option<Y> {
        let mut y_start = *y0;
        y_start[4] = 0.0;
        let mut probe = Segment {
            lp: RefCell::new(self),
            t0,
            t_end: t,
            probe: true,
            prev: (t0, y_start, Y::zeros()),
            stop: None,
        };
        let r = probe.run(y_start);
        self.discarded = None;
        r.ok().map(|(y, _)| Y::new(y[0], y[1], y[2], y[3], t - t0))
    }

    /// One whole cycle: integrate to the controller's cycle end (handling the events before
    /// it, after which the FMUs may announce new times), then the time event with the new
    /// `cycle` (Q, learning, the next gains; the plant's reset). A time event another FMU
    /// announces before it is an event without a new `cycle`.
    pub fn run_cycle(&mut self) -> Result<()> {
        let cycle = self.cycle + 1;
        self.cycle_start = self.t;
        self.next_sample = 1;
        for _ in 0..MAX_EVENTS_PER_CYCLE {
            let Some(t_next) = self.next_event else {
                return Err(Error::master(format!(
                    "{}: no next event time announced at t = {}: the cycle end is the controller's time event",
                    self.controller.name(),
                    fmt_g(self.t, 12)
                )));
            };
            if !self.advance_to(t_next)? {
                continue;
            }
            self.stats.time_events += 1;
            let y = self.solver_state();
            if self.controller_event != Some(t_next) {
                self.event_at(t_next, &y)?;
                continue;
            }
            if let Some(r) = self.recorder.as_mut() {
                r.end_of_cycle(&mut self.controller, self.y)?;
            }
            self.plant.enter_event_mode()?;
            self.controller.enter_event_mode()?;
            self.event_iteration(Some(cycle as i32))?;
            self.cycle = cycle;
            if let Some(r) = self.recorder.as_mut() {
                r.finish_cycle(&mut self.controller, cycle)?;
            }
            return Ok(());
        }
        Err(Error::master(format!(
            "more than {MAX_EVENTS_PER_CYCLE} events in cycle {cycle} (t = {}): the FMUs' events \
             chatter (the last: {} state, {} step events so far)",
            fmt_g(self.t, 12),
            self.stats.state_events,
            self.stats.step_events
        )))
    }

    /// `n` cycles.
    pub fn run_cycles(&mut self, n: usize) -> Result<()> {
        for _ in 0..n {
            self.run_cycle()?;
        }
        Ok(())
    }

    /// What happens after an accepted step from `prev` to (t, y) with derivative `dy` there: a
    /// state event stops the segment before the step is committed; a derivative the FMU
    /// refused at the accepted point ends the run (the solver would start the next step from
    /// it); otherwise the trace samples due, the inputs at t and fmi2CompletedIntegratorStep.
    fn accepted(&mut self, prev: &Point, t: f64, y: &Y, dy: &Y) -> Result<Accepted> {
        self.place(t, y)?;
        // The indicators at the new point into the second buffer (no allocation per step); they
        // become the current ones unless they crossed.
        let mut z_new = std::mem::take(&mut self.z_new);
        z_new.resize(self.z.len(), 0.0);
        let r = self.indicators(&mut z_new);
        let cross = r.is_ok() && crossed(&self.z, &z_new);
        if r.is_ok() && !cross {
            std::mem::swap(&mut self.z, &mut z_new);
        }
        self.z_new = z_new;
        r?;
        if cross {
            return Ok(Accepted::StateEvent);
        }
        if !dy.iter().all(|d| d.is_finite()) {
            return Err(self.discarded.take().unwrap_or_else(|| {
                Error::master(format!(
                    "the derivatives at the accepted point t = {} are not finite",
                    fmt_g(t, 12)
                ))
            }));
        }
        self.sample_until(prev, &(t, *y, *dy), t)?;
        self.evaluate(t, y)?;
        let enter = self.completed(true)?;
        self.stats.accepted_steps += 1;
        Ok(if enter {
            Accepted::StepEvent
        } else {
            Accepted::Continue
        })
    }

    /// The trace samples due in the accepted step from `a` to `b`, up to `limit` (before the
    /// step is committed). A sample before `a` (never due: the samples are taken in order) is
    /// skipped, never taken backwards.
    fn sample_until(&mut self, a: &Point, b: &Point, limit: f64) -> Result<()> {
        let (Some(dt), Some(t_end)) = (self.record_dt, self.controller_event) else {
            return Ok(());
        };
        let cycle = self.cycle + 1;
        if !self.recorder.as_ref().is_some_and(|r| r.records(cycle)) {
            return Ok(());
        }
        loop {
            let ts = self.cycle_start + self.next_sample as f64 * dt;
            if ts > b.0.min(limit) || ts >= t_end - 0.5 * dt {
                return Ok(());
            }
            self.next_sample += 1;
            if ts < a.0 {
                continue;
            }
            // The solver's own state there (integrated from the step's start; the interpolant
            // only if that fails): the trace has the loop's accuracy, not the interpolant's.
            let ys = self
                .integrate_from(a.0, &a.1, ts)
                .unwrap_or_else(|| hermite(a, b, ts));
            self.evaluate(ts, &ys)?;
            let y = self.y;
            if let Some(r) = self.recorder.as_mut() {
                r.sample(&mut self.controller, ts, cycle, y)?;
            }
        }
    }
}

/// The state at `t` in the step from `a` to `b`: the cubic Hermite interpolant of the states
/// and derivatives at both ends; the quadratic one through a's state and derivative and b's
/// state when b's derivative is not finite (the FMU refused it there).
fn hermite(a: &Point, b: &Point, t: f64) -> Y {
    let (t0, y0, d0) = *a;
    let (t1, y1, d1) = *b;
    let h = t1 - t0;
    if h <= 0.0 {
        return y1;
    }
    let theta = (t - t0) / h;
    if d1.iter().all(|d| d.is_finite()) {
        let (t2, t3) = (theta * theta, theta * theta * theta);
        y0 * (2.0 * t3 - 3.0 * t2 + 1.0)
            + d0 * (h * (t3 - 2.0 * t2 + theta))
            + y1 * (-2.0 * t3 + 3.0 * t2)
            + d1 * (h * (t3 - t2))
    } else {
        y0 + d0 * (h * theta) + ((y1 - y0) - d0 * h) * (theta * theta)
    }
}

/// The error of an FMU that asked to end the simulation, with what it logged.
fn terminated(s: &impl MeSlave, call: &str, t: f64) -> Error {
    let messages = s.recent_messages();
    let why = if messages.is_empty() {
        "no message logged (instantiate with loggingOn to see the reason)".to_string()
    } else {
        messages.join("; ")
    };
    Error::master(format!(
        "{}: {call} at t = {} returned terminateSimulation = fmi2True: {why}",
        s.name(),
        fmt_g(t, 12)
    ))
}

/// Whether an indicator changed its domain (z > 0 against z ≤ 0) between two points.
fn crossed(z0: &[f64], z1: &[f64]) -> bool {
    z0.iter().zip(z1).any(|(a, b)| (*a > 0.0) != (*b > 0.0))
}

/// What an accepted step calls for.
enum Accepted {
    Continue,
    /// fmi2CompletedIntegratorStep returned enterEventMode: an event at this point.
    StepEvent,
    /// An event indicator changed its domain during the step (not committed).
    StateEvent,
}

/// Why a segment of integration stopped before its end.
enum Stop {
    StepEvent(f64, Y),
    StateEvent { before: Point, after: Point },
}

/// An accepted point of the solver: time, state, derivative.
type Point = (f64, Y, Y);

/// One call of the solver from `t0` to `t_end` through the FMUs.
struct Segment<'a, P: MeSlave, C: MeSlave> {
    lp: RefCell<&'a mut MeLoop<P, C>>,
    t0: f64,
    t_end: f64,
    /// The re-integration of an event's location: nothing is called after accepted steps.
    probe: bool,
    /// The last accepted point.
    prev: Point,
    stop: Option<Stop>,
}

impl<P: MeSlave, C: MeSlave> Segment<'_, P, C> {
    fn time(&self, y: &Y) -> f64 {
        (self.t0 + y[4]).min(self.t_end)
    }

    /// Run the solver; the state at its end and why it stopped early, if it did.
    fn run(&mut self, y0: Y) -> Result<(Y, Option<Stop>)> {
        let span = self.t_end - self.t0;
        let o = self.lp.get_mut().options;
        if span <= 0.0 {
            return Ok((y0, None));
        }
        let mut solver = Dop853::from_param(
            &mut *self,
            0.0,
            span,
            span,
            y0,
            o.rtol,
            o.atol,
            0.9,
            0.0,
            0.333,
            6.0,
            o.max_step,
            0.0,
            MAX_STEPS,
            u32::MAX,
            OutputType::Sparse,
        );
        let r = solver.integrate();
        let y_end = solver.y_out().last().copied().unwrap_or(y0);
        let t_reached = solver.x_out().last().copied().unwrap_or(0.0);
        drop(solver);
        let lp = self.lp.get_mut();
        if let Some(e) = lp.failed.take() {
            return Err(e);
        }
        let stats = match r {
            Ok(stats) => stats,
            Err(e) => {
                let discard = lp.discarded.take().map_or(String::new(), |d| {
                    format!("; the last refused evaluation: {d}")
                });
                let (t, y, _) = self.prev;
                let mut z = vec![0.0; lp.z.len()];
                let near = match lp.place(t, &y).and_then(|()| lp.indicators(&mut z)) {
                    Ok(()) if !z.is_empty() => format!(
                        "; {}'s event indicators at the last accepted point t = {}: {}",
                        lp.plant.name(),
                        fmt_g(t, 12),
                        z.iter()
                            .map(|v| fmt_g(*v, 4))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    _ => String::new(),
                };
                return Err(Error::master(format!(
                    "the Model Exchange solver (DOP853, rtol {}) failed between t = {} and {}: {e:?}{near}{discard}",
                    fmt_g(o.rtol, 3),
                    fmt_g(self.t0, 12),
                    fmt_g(self.t_end, 12)
                )));
            }
        };
        if !self.probe {
            lp.stats.rejected_steps += stats.rejected_steps as u64;
        }
        lp.stats.evaluations += stats.num_eval as u64;
        let stop = self.stop.take();
        if stop.is_none() && (t_reached - span).abs() > 1e-12 * span.max(self.t0.abs()) {
            return Err(Error::master(format!(
                "the Model Exchange solver stopped at t = {} before t = {}",
                fmt_g(self.t0 + t_reached, 12),
                fmt_g(self.t_end, 12)
            )));
        }
        Ok((y_end, stop))
    }
}

impl<P: MeSlave, C: MeSlave> System<f64, Y> for &mut Segment<'_, P, C> {
    fn system(&self, _tau: f64, y: &Y, dy: &mut Y) {
        let t = self.time(y);
        let mut lp = self.lp.borrow_mut();
        if lp.failed.is_some() {
            *dy = Y::zeros();
            return;
        }
        // A stage after a refused one: no FMU sees a non-finite state; the step is rejected.
        if !y.iter().all(|v| v.is_finite()) {
            *dy = Y::repeat(f64::INFINITY);
            return;
        }
        match lp.derivatives(t, y) {
            Ok(d) => *dy = d,
            // fmi2Discard from an evaluation: "reduce the step size" (FMI 2.0.5 §3.2.2). An
            // infinite derivative makes the solver's error estimate infinite, so it rejects
            // the step and retries with a third of it.
            Err(e) if e.status == Some(DISCARD) => {
                lp.discarded = Some(e);
                *dy = Y::repeat(f64::INFINITY);
            }
            Err(e) => {
                lp.failed = Some(e);
                *dy = Y::zeros();
            }
        }
    }

    fn solout(&mut self, _tau: f64, y: &Y, dy: &Y) -> bool {
        let t = self.time(y);
        let lp = self.lp.get_mut();
        if lp.failed.is_some() {
            return true;
        }
        if self.probe {
            return false;
        }
        let prev = self.prev;
        match lp.accepted(&prev, t, y, dy) {
            Ok(Accepted::Continue) => {
                self.prev = (t, *y, *dy);
                false
            }
            Ok(Accepted::StateEvent) => {
                self.stop = Some(Stop::StateEvent {
                    before: self.prev,
                    after: (t, *y, *dy),
                });
                true
            }
            // A step event at the segment's end is the time event's: one Event Mode there.
            Ok(Accepted::StepEvent) if t < self.t_end - 1e-12 * self.t_end.abs().max(1.0) => {
                self.stop = Some(Stop::StepEvent(t, *y));
                true
            }
            Ok(Accepted::StepEvent) => {
                self.prev = (t, *y, *dy);
                false
            }
            Err(e) => {
                lp.failed = Some(e);
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The interpolant of a step reproduces a cubic exactly from both ends' values and
    /// slopes, and a quadratic from a's value and slope and b's value when b's slope is not
    /// finite.
    #[test]
    fn hermite_is_exact_for_cubics_and_quadratics() {
        let (t0, t1) = (0.3, 0.55);
        let cubic = |t: f64| 2.0 - 3.0 * t + 0.5 * t * t - 4.0 * t * t * t;
        let slope = |t: f64| -3.0 + t - 12.0 * t * t;
        let quad = |t: f64| 1.0 + 2.0 * t - 7.0 * t * t;
        let at = |f: &dyn Fn(f64) -> f64, t: f64| Y::repeat(f(t));
        let a = (t0, at(&cubic, t0), at(&slope, t0));
        let b = (t1, at(&cubic, t1), at(&slope, t1));
        let qa = (t0, at(&quad, t0), Y::repeat(2.0 - 14.0 * t0));
        let qb = (t1, at(&quad, t1), Y::repeat(f64::INFINITY));
        for k in 0..=10 {
            let t = t0 + (t1 - t0) * k as f64 / 10.0;
            assert!((hermite(&a, &b, t)[0] - cubic(t)).abs() < 1e-13, "{t}");
            assert!((hermite(&qa, &qb, t)[2] - quad(t)).abs() < 1e-13, "{t}");
        }
    }

    /// A crossing is a change of domain z > 0 against z ≤ 0, in either direction, of any
    /// indicator; touching zero from above counts, staying at zero does not.
    #[test]
    fn crossings_are_changes_of_domain() {
        assert!(crossed(&[1.0], &[-1.0]));
        assert!(crossed(&[1.0], &[0.0]));
        assert!(crossed(&[-1.0], &[1e-300]));
        assert!(!crossed(&[0.0], &[-1.0]));
        assert!(!crossed(&[2.0, -1.0], &[1.0, -3.0]));
        assert!(crossed(&[2.0, -1.0], &[1.0, 3.0]));
        assert!(!crossed(&[], &[]));
    }
}
