//! The control law of eq. `example_u` for masters that HOLD the controller's output over a
//! communication step and pass no derivatives (docs/design.md, "Masters that hold the voltage"):
//!
//! - **Jacobi**: both FMUs step [t_k, t_k + h] in parallel from the values of t_k. The
//!   controller is given y(t_k); over that same step the plant holds the value the controller
//!   output at the end of its previous doStep (`u_run`); the value output now is held over
//!   [t_{k+1}, t_{k+2}]. So the controller first predicts the plant over the running step, then
//!   plans the held value from the predicted state.
//! - **Gauss–Seidel, held**: plant first; the controller is given y(t_{k+1}) and its output is
//!   held over [t_{k+1}, t_{k+2}]: it plans from its inputs directly.
//!
//! # The model of the predictions
//!
//! The nominal equations (eq. `nonlin_model` with the nominal k, η) plus a disturbance on the
//! acceleration d(s) = d0 + d1·s, s the time since the instant the inputs describe:
//!   x' = v,  v' = A(x, v, i) + d(s),  i' = (b+x)/a·(u − R i) + i v/(b+x),
//! with A the nominal acceleration, d0 = acc_measured − A(y) (δk(x0 − x)/m − δη v/m in truth)
//! and d1 the backward difference of d0 over the last step (0 at a cycle's first step).
//!
//! # Planning the held value over one hold interval from a state ŝ
//!
//! 1. The continuous closed loop (the law at the four RK4 stages, one step) over the interval
//!    from the *virtual* state ṽ: ŝ with the current that makes the nominal acceleration larger
//!    by the carried offset o. End state s*, RK4 mean ū of u. 4 law evaluations.
//! 2. The model under a held value c from ŝ (the plant FMU's integrator at rtol 1e-10, no law evaluation):
//!    end state s_c. c solves the force-consistent condition
//!    r(c) = (a_c − a*) + 2·(v_c − v*)/h + o = 0
//!    ((v_c − v*)/h is the mean acceleration error over the interval, since ŝ and ṽ share v): the
//!    mean acceleration error vanishes, so v and x do not drift by the ripple a held value leaves
//!    within a step, and the end error settles in one step. r is nearly affine in c: one secant
//!    step from c = ū.
//! 3. o ← a* − a_c: the offset the next plan's virtual state carries.
//!
//! The finished cycle's terminal error is taken on the virtual state predicted to t_f (the
//! plant's acceleration at a communication point is off the continuous loop's by the ripple).
//! Measured against the continuous loop (docs/design.md, "Masters that hold the voltage", and
//! `tests/held.rs`): third order in h.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use fmu_plant::adaptive;
use fmu_plant::physics::State;

use fmu_plant::rk4;

use crate::coupling::{substeps, Coupling};
use crate::law::{tracking_error, CycleLaw, LawError, Measurement, NominalModel};

/// The tolerance and the substep bound of the held-voltage predictions (the plant's default
/// tolerance is 1e-8).
const PREDICTION_RTOL: f64 = 1e-10;
const PREDICTION_MAX_SUBSTEPS: u32 = 100_000;

/// ω·h up to which a held voltage keeps the loop within the project's accuracy, ω = √(k/m)
/// the spring's angular frequency: measured on the plain master (paper.json's plant, one
/// passive cycle, Gauss–Seidel and Jacobi), the worst signal is 5.8e-4 of its range at
/// h = 1e-4 s (ωh = 0.077) and 4.6e-3 at 2e-4 s (0.15), third order in h (docs/design.md,
/// "The communication step").
const HELD_OMEGA_H: f64 = 0.16;

/// The longest communication step [s] for a held voltage on the stiffest plant the bounds
/// allow (k + δk_max).
pub fn largest_step(model: &NominalModel) -> f64 {
    let pl = &model.plant;
    HELD_OMEGA_H / ((pl.spring_stiffness + model.delta_stiffness_max) / pl.mass).sqrt()
}

/// d(s) = d0 + d1·s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Disturbance {
    pub d0: f64,
    pub d1: f64,
}

impl Disturbance {
    #[inline]
    fn at(&self, s: f64) -> f64 {
        self.d0 + self.d1 * s
    }
}

fn state(y: &Measurement) -> State {
    y.state()
}

/// The law on the model of the held-voltage predictions.
impl CycleLaw<'_> {
    /// The model's measurement at a state: acc = A + d.
    #[inline]
    fn measurement_at(&self, s: &State, d: f64) -> Measurement {
        Measurement {
            x: s.x,
            v: s.v,
            acc: self.model.plant.acceleration(s) + d,
            i: s.i,
        }
    }

    #[inline]
    fn state_rate(&self, s: &State, u: f64, d: f64) -> State {
        State {
            x: s.v,
            v: self.model.plant.acceleration(s) + d,
            i: self.model.plant.current_rate(s, u),
        }
    }

    /// u of eq. `example_u` at reference time τ for the model state s. τ is accumulated step by
    /// step: a stage meant to sit at t_f may land a few ulp past it, where the reference holds
    /// (zero jerk); such a τ is taken as t_f.
    #[inline]
    fn u_at_state(&self, tau: f64, s: &State, d: f64) -> Result<f64, LawError> {
        let tf = self.reference.cycle_time;
        let tau = if tau > tf && tau - tf <= 1e-9 * tf {
            tf
        } else {
            tau
        };
        self.u(tau, &self.measurement_at(s, d))
    }

    /// The model under the constant voltage c from s over [s0, s0 + h]: its end state, with the
    /// plant FMU's own error-controlled integrator (`fmu_plant::adaptive`) at a tighter
    /// tolerance, so that the prediction is at least as accurate as the plant it predicts (with
    /// a cruder one the plan's error floor is the prediction's: x 8e-8 of its range at 1e-5 s
    /// with RK4 on 5 µs substeps against 3.8e-8 with the pair). If it fails (the model leaves
    /// its domain within the step), RK4 on ⌈h / 5 µs⌉ substeps gives the state it reaches.
    fn under_held(&self, s: &State, c: f64, dist: &Disturbance, s0: f64, h: f64) -> State {
        let f = |tau: f64, y: &[f64; 3]| {
            let st = State {
                x: y[0],
                v: y[1],
                i: y[2],
            };
            let r = self.state_rate(&st, c, dist.at(s0 + tau));
            [r.x, r.v, r.i]
        };
        let plant = &self.model.plant;
        if let Ok((end, _)) = adaptive::integrate_rhs(
            &f,
            plant.coil_b,
            s,
            0.0,
            h,
            PREDICTION_RTOL,
            PREDICTION_MAX_SUBSTEPS,
        ) {
            return end;
        }
        let n = substeps(h);
        let dt = h / n as f64;
        let mut st = *s;
        for k in 0..n {
            let t = s0 + k as f64 * dt;
            st = rk4::step(&st, dt, |_, c_node, y| {
                self.state_rate(y, c, dist.at(t + c_node))
            });
        }
        st
    }

    /// The measurement h before `y` on the model under the held voltage c (RK4 backwards on
    /// ⌈h / 5 µs⌉ substeps, the acceleration disturbance of y held).
    pub fn back_over_held(&self, y: &Measurement, c: f64, h: f64) -> Measurement {
        let d0 = y.acc - self.model.plant.acceleration(&state(y));
        let n = substeps(h);
        let dt = h / n as f64;
        let mut st = state(y);
        for _ in 0..n {
            st = rk4::step(&st, -dt, |_, _, s| self.state_rate(s, c, d0));
        }
        self.measurement_at(&st, d0)
    }

    /// The model's continuous closed loop (the law at every RK4 stage, one step) from s at
    /// reference time τ over [s0, s0 + h]: the end state and the RK4 mean of u.
    fn closed_loop_step(
        &self,
        s: &State,
        dist: &Disturbance,
        s0: f64,
        tau: f64,
        h: f64,
    ) -> Result<(State, f64), HeldError> {
        let mut u = [0.0; 4];
        let end = rk4::try_step(s, h, |stage, c, y| {
            let d = dist.at(s0 + c);
            u[stage] = self.u_at_state(tau + c, y, d)?;
            Ok::<_, HeldError>(self.state_rate(y, u[stage], d))
        })?;
        if !(end.is_finite() && self.model.plant.coil_b + end.x > 0.0) {
            return Err(HeldError::LeftDomain { state: end });
        }
        Ok((end, (u[0] + 2.0 * (u[1] + u[2]) + u[3]) / 6.0))
    }
}

/// Why a held value could not be planned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HeldError {
    Law(LawError),
    /// The closed-loop prediction left the model's domain (gap closed or not finite).
    LeftDomain {
        state: State,
    },
    /// The held-value condition does not depend on the held value (no current).
    FlatCondition {
        slope: f64,
    },
}

impl From<LawError> for HeldError {
    fn from(e: LawError) -> Self {
        HeldError::Law(e)
    }
}

impl std::fmt::Display for HeldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HeldError::Law(e) => e.fmt(f),
            HeldError::LeftDomain { state } => write!(
                f,
                "the closed-loop prediction left the model's domain: x = {} m, v = {} m/s, i = {} A",
                state.x, state.v, state.i
            ),
            HeldError::FlatCondition { slope } => write!(
                f,
                "the held-voltage condition has slope {slope}: the held value cannot be chosen"
            ),
        }
    }
}

/// What the controller keeps between doSteps in a held-input coupling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Held {
    /// Reference time: Jacobi, of the instant the NEXT inputs describe; Gauss–Seidel, of the
    /// last inputs [s].
    pub tau: f64,
    /// The value the plant holds over the running step (the last output) [V].
    pub u_run: f64,
    /// The disturbance at the previous inputs of the running cycle [m/s²].
    d_prev: Option<f64>,
    /// Virtual minus plant acceleration at the start of the next hold interval [m/s²].
    offset: f64,
    /// The plant's reset state: the inputs at initialization (the plant starts in it).
    reset: Measurement,
    /// Gauss–Seidel: the previous inputs, their reference time and their disturbance.
    last: Option<(Measurement, f64, Disturbance)>,
    /// No doStep yet.
    first: bool,
}

impl Held {
    /// Initialization: the inputs y0 (the plant's reset state) and the value output for the
    /// first step, c0 (the law at y0: the step is not known yet).
    pub fn new(y0: &Measurement, c0: f64, model: &NominalModel) -> Held {
        let d0 = y0.acc - model.plant.acceleration(&state(y0));
        Held {
            tau: 0.0,
            u_run: c0,
            d_prev: None,
            offset: 0.0,
            reset: *y0,
            last: Some((*y0, 0.0, Disturbance { d0, d1: 0.0 })),
            first: true,
        }
    }

    /// The inputs the controller received at initialization (its assumed reset state).
    pub fn reset_state(&self) -> &Measurement {
        &self.reset
    }

    /// A restored held-input state: every number finite, times non-negative.
    pub fn check_restored(&self) -> Result<(), String> {
        let m = |y: &Measurement| [y.x, y.v, y.acc, y.i];
        let mut xs = vec![
            self.tau,
            self.u_run,
            self.offset,
            self.d_prev.unwrap_or(0.0),
        ];
        xs.extend(m(&self.reset));
        if let Some((y, t, d)) = &self.last {
            xs.extend(m(y));
            xs.extend([*t, d.d0, d.d1]);
        }
        if !xs.iter().all(|x| x.is_finite()) || self.tau < 0.0 {
            return Err(format!(
                "the held-input state is not finite or its reference time tau = {} s is negative",
                self.tau
            ));
        }
        Ok(())
    }

    /// The master held `u` over the first step instead of the value output at
    /// initialization. The first step's deviation from the continuous loop is carried into the
    /// virtual state as for the law's own first value (docs/design.md measures the
    /// alternative, correcting it through the law: the gap closes within 0.07 s at 5e-5 s).
    pub fn first_step_held(&mut self, u: f64) {
        self.u_run = u;
    }

    /// The first doStep's inputs `y` were not one step from the inputs at initialization (the
    /// master passed no values there and the plant starts elsewhere): the plant's reset state
    /// is taken from them. Jacobi: they are it (the plant has not stepped), and the first
    /// step's deviation from the continuous loop is carried from them as usual. Plant first:
    /// they are the state after the first step under the held value output at initialization,
    /// so the reset state is estimated by integrating the model back over h under that value,
    /// and the first step's deviation carried from the estimate. Returns the reset state.
    pub fn take_first_inputs(
        &mut self,
        law: &CycleLaw,
        y: &Measurement,
        coupling: Coupling,
        h: f64,
    ) -> Measurement {
        let start = if coupling == Coupling::Jacobi {
            *y
        } else {
            let start = law.back_over_held(y, self.u_run, h);
            let d0 = start.acc - law.model.plant.acceleration(&state(&start));
            self.last = Some((start, 0.0, Disturbance { d0, d1: 0.0 }));
            start
        };
        self.reset = start;
        self.offset = 0.0;
        start
    }

    /// The automatic coupling found the other order at a doStep of the first cycle: the
    /// quantities the two orders share (the reference time, the held value, the last
    /// disturbance) stay; the carried offset and the plant-first memory start afresh.
    pub fn switch_order(&mut self) {
        self.first = false;
        self.offset = 0.0;
        self.last = None;
    }

    fn disturbance(&self, law: &CycleLaw, y: &Measurement, h: f64) -> (f64, Disturbance) {
        let d0 = y.acc - law.model.plant.acceleration(&state(y));
        let d1 = self.d_prev.map_or(0.0, |dp| (d0 - dp) / h);
        (d0, Disturbance { d0, d1 })
    }

    /// The virtual state: s with the current that makes the nominal acceleration larger by the
    /// carried offset.
    fn virtual_state(&self, law: &CycleLaw, s: &State) -> State {
        let pl = &law.model.plant;
        let g = pl.coil_b + s.x;
        let i2 = s.i * s.i - 2.0 * g * g * pl.mass * self.offset / pl.coil_a;
        State {
            i: s.i.signum() * i2.max(0.0).sqrt(),
            ..*s
        }
    }

    /// The held value over [τ, τ + h] for the plant at ŝ (time s0 after the inputs).
    fn plan(
        &mut self,
        law: &CycleLaw,
        s: &State,
        dist: &Disturbance,
        s0: f64,
        tau: f64,
        h: f64,
    ) -> Result<f64, HeldError> {
        let virt = self.virtual_state(law, s);
        let (cont, mean_u) = law.closed_loop_step(&virt, dist, s0, tau, h)?;
        let acc = |st: &State, t: f64| law.model.plant.acceleration(st) + dist.at(t);
        let ea0 = acc(s, s0) - acc(&virt, s0);
        let acc_star = acc(&cont, s0 + h);
        let residual = |p: &State| (acc(p, s0 + h) - acc_star) + (2.0 * (p.v - cont.v) / h - ea0);
        let c0 = mean_u;
        let dc = 1e-3 * c0.abs().max(1.0);
        let r0 = residual(&law.under_held(s, c0, dist, s0, h));
        let r1 = residual(&law.under_held(s, c0 + dc, dist, s0, h));
        let slope = (r1 - r0) / dc;
        if !(slope.is_finite() && slope != 0.0) {
            return Err(HeldError::FlatCondition { slope });
        }
        let c = c0 - r0 / slope;
        let end = law.under_held(s, c, dist, s0, h);
        let pl = &law.model.plant;
        self.offset = pl.acceleration(&cont) - pl.acceleration(&end);
        Ok(c)
    }

    /// The first doStep: the value held over the first step was the law at the initial
    /// inputs, not a plan (the step was unknown). Carry its deviation from the continuous loop
    /// into the virtual state.
    fn absorb_first_step(
        &mut self,
        law: &CycleLaw,
        y0: &Measurement,
        dist: &Disturbance,
        h: f64,
        held_end: &State,
    ) -> Result<(), HeldError> {
        if std::mem::replace(&mut self.first, false) {
            let (cont, _) = law.closed_loop_step(&state(y0), dist, 0.0, 0.0, h)?;
            let pl = &law.model.plant;
            self.offset = pl.acceleration(&cont) - pl.acceleration(held_end);
        }
        Ok(())
    }

    /// The step that sees a new cycle counter: the finished cycle's tracking error at t_f,
    /// predicted on the virtual state (with the finished cycle's gains in `law`). Then the
    /// cycle restarts: call [`Held::plan_cycle_start`] with the new gains.
    pub fn cycle_end(
        &mut self,
        law: &CycleLaw,
        coupling: Coupling,
        y: &Measurement,
        h: f64,
    ) -> Vector3<f64> {
        let (from, tau_from, dist) = match coupling {
            // The inputs describe t_f − h of the finished cycle.
            Coupling::Jacobi => (*y, self.tau, self.disturbance(law, y, h).1),
            // The inputs are the reset state; the cycle ended one step after the last inputs.
            _ => self.last.unwrap_or((*y, self.tau, Disturbance::default())),
        };
        let end = law.under_held(&state(&from), self.u_run, &dist, 0.0, h);
        let virt = self.virtual_state(law, &end);
        let m = law.measurement_at(&virt, dist.at(h));
        let tf = law.reference.cycle_time;
        tracking_error(&m, &law.reference.at((tau_from + h).min(tf)))
    }

    /// The held value for the first step of a new cycle, from the known reset state (no step
    /// of stale control: under Jacobi the inputs are still the pre-reset state).
    pub fn plan_cycle_start(
        &mut self,
        law: &CycleLaw,
        coupling: Coupling,
        y: &Measurement,
        h: f64,
    ) -> Result<f64, HeldError> {
        self.tau = 0.0;
        self.d_prev = None;
        self.offset = 0.0;
        self.first = false;
        let start = if coupling == Coupling::Jacobi {
            self.reset
        } else {
            self.reset = *y;
            *y
        };
        let d0 = start.acc - law.model.plant.acceleration(&state(&start));
        let dist = Disturbance { d0, d1: 0.0 };
        let c = self.plan(law, &state(&start), &dist, 0.0, 0.0, h)?;
        if coupling != Coupling::Jacobi {
            self.d_prev = Some(d0);
            self.last = Some((start, 0.0, dist));
        }
        self.u_run = c;
        Ok(c)
    }

    /// An ordinary doStep of length h with inputs y: the value the plant will hold over the
    /// next step, and the plant's measurement at the end of this step (Jacobi: predicted; the
    /// inputs otherwise).
    pub fn step(
        &mut self,
        law: &CycleLaw,
        coupling: Coupling,
        y: &Measurement,
        h: f64,
    ) -> Result<(f64, Measurement), HeldError> {
        let (c, now) = if coupling == Coupling::Jacobi {
            if self.tau == 0.0 && !self.first {
                // The inputs of the step from a cycle's start are the plant's reset state: the
                // next cycle starts from them (they may differ from the inputs at
                // initialization when the master did not exchange them).
                self.reset = *y;
            }
            let (d0, dist) = self.disturbance(law, y, h);
            let running = law.under_held(&state(y), self.u_run, &dist, 0.0, h);
            self.absorb_first_step(law, y, &dist, h, &running)?;
            let tau = self.tau + h;
            let c = self.plan(law, &running, &dist, h, tau, h)?;
            self.d_prev = Some(d0);
            self.tau = tau;
            (c, law.measurement_at(&running, dist.at(h)))
        } else {
            if self.first {
                if let Some((yl, _, _)) = self.last {
                    let (_, dl) = self.disturbance(law, &yl, h);
                    let held = law.under_held(&state(&yl), self.u_run, &dl, 0.0, h);
                    self.absorb_first_step(law, &yl, &dl, h, &held)?;
                }
            }
            let tau = self.tau + h;
            let (d0, dist) = self.disturbance(law, y, h);
            let c = self.plan(law, &state(y), &dist, 0.0, tau, h)?;
            self.d_prev = Some(d0);
            self.last = Some((*y, tau, dist));
            self.tau = tau;
            (c, *y)
        };
        self.u_run = c;
        Ok((c, now))
    }
}
