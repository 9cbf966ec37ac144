//! A co-simulation of plant and controller through the FMI layer's `Instance` (no C ABI), on
//! the project's one loop (`cosim::Loop`), for the controller's tests.
#![allow(dead_code)]

use std::ops::{Deref, DerefMut};

pub use cosim::Log;
use cosim::{Hooks, Safe, Value};
use fmi2_slave::{Model, Status};

use fmu_controller::{vr as cvr, Controller};
use fmu_plant::{vr as pvr, Plant};

/// A controller parameter by name.
#[derive(Clone, Copy, Debug)]
pub enum P {
    R(&'static str, f64),
    I(&'static str, i32),
    B(&'static str, bool),
}

impl P {
    fn entry(&self) -> (&'static str, Value) {
        match *self {
            P::R(n, x) => (n, Value::Number(x)),
            P::I(n, x) => (n, Value::Number(x as f64)),
            P::B(n, x) => (n, Value::Bool(x)),
        }
    }
}

pub type Inner = cosim::Loop<Safe<Plant, Log>, Safe<Controller, Log>>;

/// The loop with the tests' conveniences; `lp.plant` and `lp.controller` reach the FMI
/// layer's instances (`Safe` dereferences to `Instance`).
pub struct Loop(pub Inner);

impl Deref for Loop {
    type Target = Inner;
    fn deref(&self) -> &Inner {
        &self.0
    }
}

impl DerefMut for Loop {
    fn deref_mut(&mut self) -> &mut Inner {
        &mut self.0
    }
}

/// Samples of one cycle at the communication points `t` (the values before the step from
/// `t`: the plant outputs and the voltage the plant is driven with from `t`).
#[derive(Clone, Debug, Default)]
pub struct Record {
    pub t: Vec<f64>,
    pub x: Vec<f64>,
    pub v: Vec<f64>,
    pub acc: Vec<f64>,
    pub i: Vec<f64>,
    pub u: Vec<f64>,
}

impl Record {
    fn sample(&mut self, lp: &Inner) {
        let p = lp.plant.values();
        self.t.push(lp.clock.now());
        self.x.push(p.r(pvr::X));
        self.v.push(p.r(pvr::V));
        self.acc.push(p.r(pvr::ACC));
        self.i.push(p.r(pvr::I));
        self.u.push(p.r(pvr::U));
    }
}

/// Records every `every` steps of a cycle (none if 0).
struct Sampler {
    every: usize,
    record: Record,
}

impl Hooks<Safe<Plant, Log>, Safe<Controller, Log>> for Sampler {
    fn step_finished(&mut self, lp: &mut Inner, _cycle: usize, k: usize) -> cosim::Result<()> {
        if self.every > 0 && (k + 1).is_multiple_of(self.every) && k + 1 < lp.clock.steps {
            self.record.sample(lp);
        }
        Ok(())
    }
}

/// The status a failed call returned (fmi2Error for a master-side error).
pub fn status(e: cosim::Error) -> Status {
    match e.status {
        Some(1) => Status::Warning,
        Some(2) => Status::Discard,
        Some(4) => Status::Fatal,
        _ => Status::Error,
    }
}

impl Loop {
    /// Instantiate and initialize both FMUs with the given parameters.
    pub fn new(h: f64, plant_params: &[(&str, f64)], controller_params: &[P]) -> Loop {
        Loop::with_coupling(
            h,
            plant_params,
            controller_params,
            cosim::Coupling::Derivatives,
        )
    }

    /// The same with the given coupling of the master (the controller's `coupling` parameter
    /// set to match unless named).
    pub fn with_coupling(
        h: f64,
        plant_params: &[(&str, f64)],
        controller_params: &[P],
        coupling: cosim::Coupling,
    ) -> Loop {
        let plant = Safe::instantiate("plant", Log::default(), false).unwrap();
        let controller = Safe::instantiate("controller", Log::default(), false).unwrap();
        let plant_values: Vec<(&str, Value)> = plant_params
            .iter()
            .map(|(n, x)| (*n, Value::Number(*x)))
            .collect();
        let controller_values: Vec<(&str, Value)> =
            controller_params.iter().map(P::entry).collect();
        let inner = Inner::initialize(
            plant,
            controller,
            plant_values.iter().map(|(n, v)| (*n, v)),
            controller_values.iter().map(|(n, v)| (*n, v)),
            h,
            coupling,
        )
        .unwrap_or_else(|e| panic!("initialization: {e}"));
        Loop(inner)
    }

    /// The steps of a cycle.
    pub fn steps_per_cycle(&self) -> usize {
        self.clock.steps
    }

    /// The current communication point.
    pub fn time(&self) -> f64 {
        self.clock.now()
    }

    /// One macro step; `event` raises the cycle input of both FMUs for this step.
    pub fn step(&mut self, event: bool) -> Result<(), Status> {
        if event {
            self.0.cycle += 1;
        }
        let cycle = self.0.cycle as i32;
        self.0.step(event.then_some(cycle)).map_err(status)
    }

    /// Run one cycle; the last step of the cycle carries the event. Returns the samples every
    /// `record_every` steps from the cycle start.
    pub fn cycle(&mut self, record_every: usize) -> Result<Record, Status> {
        let mut s = Sampler {
            every: record_every,
            record: Record::default(),
        };
        if record_every > 0 {
            s.record.sample(&self.0);
        }
        self.0.run_cycle(&mut s).map_err(status)?;
        Ok(s.record)
    }

    pub fn controller_real(&self, vr: u32) -> f64 {
        self.controller.values().r(vr)
    }
}

// ---------------------------------------------------------------------------------------
// Scenarios and the references the co-simulation is compared with.

use fmi2_slave::Values;
use fmu_controller::monolithic::{self, CycleResult, Options};
use fmu_controller::Settings;
use fmu_controller::{settings_from, VARIABLES};
use fmu_plant::physics::{Params, State};
use nalgebra::{Matrix3, Vector3};

/// The paper's uncertainty (scenarios/paper.json): δk = +0.1 % of k, δη = +1 % of η.
pub const DELTA_STIFFNESS: f64 = 158.0;
pub const DELTA_DAMPING: f64 = 0.0753;

/// The true plant of the uncertainty scenario.
pub const UNCERTAIN_PLANT: &[(&str, f64)] = &[
    ("delta_stiffness", DELTA_STIFFNESS),
    ("delta_damping", DELTA_DAMPING),
];

/// The controller's bounds of the uncertainty scenario: twice the true deviations.
pub fn uncertain_bounds() -> Vec<P> {
    vec![
        P::R("delta_stiffness_max", 2.0 * DELTA_STIFFNESS),
        P::R("delta_damping_max", 2.0 * DELTA_DAMPING),
    ]
}

/// `a` followed by `b`.
pub fn with(a: Vec<P>, b: Vec<P>) -> Vec<P> {
    a.into_iter().chain(b).collect()
}

/// The controller's parameter values as the FMU would hold them.
pub fn controller_values(params: &[P]) -> Values {
    let mut values = Values::from_start(VARIABLES);
    for p in params {
        let name = match p {
            P::R(n, _) | P::I(n, _) | P::B(n, _) => *n,
        };
        let vr = Controller::INFO
            .by_name(name)
            .unwrap_or_else(|| panic!("controller has no {name}"))
            .vr;
        match p {
            P::R(_, x) => values.set_r(vr, *x),
            P::I(_, x) => values.set_i(vr, *x),
            P::B(_, x) => values.set_b(vr, *x),
        }
    }
    values
}

pub fn controller_settings(params: &[P]) -> Settings {
    settings_from(&controller_values(params)).unwrap()
}

/// The true plant parameters and its reset state, exactly as the plant FMU computes them.
pub fn plant_setup(plant_params: &[(&str, f64)]) -> (Params, State) {
    let mut values = Values::from_start(fmu_plant::VARIABLES);
    for (name, x) in plant_params {
        values.set_r(Plant::INFO.by_name(name).unwrap().vr, *x);
    }
    let params = fmu_plant::params_from(&values);
    let x = values.r(pvr::X_START);
    let start = State {
        x,
        v: values.r(pvr::V_START),
        i: params.holding_current(x).unwrap(),
    };
    (params, start)
}

/// The monolithic continuous-time reference of the same scenario.
pub fn monolithic(
    plant_params: &[(&str, f64)],
    controller_params: &[P],
    cycles: usize,
    opts: &Options,
) -> Vec<CycleResult> {
    let (params, start) = plant_setup(plant_params);
    monolithic::run(
        &params,
        &start,
        &controller_settings(controller_params),
        cycles,
        opts,
    )
    .unwrap()
}

/// z(t) = exp(Ã t) z(0), the tracking error of the exactly linearized nominal loop.
pub fn exact_z(a: &Matrix3<f64>, z0: &Vector3<f64>, t: f64) -> Vector3<f64> {
    (a * t).exp() * z0
}

/// max_t |a(t) − b(t)| / (max_t b − min_t b): the deviation of `a` from `b` in units of
/// `b`'s range.
pub fn deviation_of_range(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let (lo, hi) = b
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
            (l.min(x), h.max(x))
        });
    let dev = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    dev / (hi - lo)
}

impl Loop {
    /// The controller's gains K1, K2, K3, k and its last Q.
    pub fn gains(&self) -> [f64; 4] {
        let v = self.controller.values();
        [v.r(cvr::K1), v.r(cvr::K2), v.r(cvr::K3), v.r(cvr::K)]
    }

    pub fn candidate(&self) -> [f64; 4] {
        let v = self.controller.values();
        [
            v.r(cvr::K1_CANDIDATE),
            v.r(cvr::K2_CANDIDATE),
            v.r(cvr::K3_CANDIDATE),
            v.r(cvr::K_CANDIDATE),
        ]
    }

    /// The dither-free centre K1_centre..k_centre.
    pub fn centre(&self) -> [f64; 4] {
        let v = self.controller.values();
        [
            v.r(cvr::K1_CENTRE),
            v.r(cvr::K2_CENTRE),
            v.r(cvr::K3_CENTRE),
            v.r(cvr::K_CENTRE),
        ]
    }

    /// Set K1_external..k_external (tunable: the next cycle start applies them).
    pub fn set_external(&mut self, g: [f64; 4]) -> Result<(), Status> {
        self.0
            .controller
            .instance
            .set_real(
                &[
                    cvr::K1_EXTERNAL,
                    cvr::K2_EXTERNAL,
                    cvr::K3_EXTERNAL,
                    cvr::K_EXTERNAL,
                ],
                &g,
            )
            .map_err(|r| r.status())
    }

    /// The messages logged by either FMU.
    pub fn messages(&self) -> Vec<String> {
        let mut all = self.plant.sink().texts();
        all.extend(self.controller.sink().texts());
        all
    }
}

// ---------------------------------------------------------------------------------------
// An independent statement of the learning law, to check the FMU's gains against.

/// Eq. `partial_para_estimat` with the gains update of eq. `gains_update`, the paper's
/// amplitude schedule and the safeguard, written out once more from the paper (not from
/// `mes.rs`): ẋ_j = a_j sin(ω_j t − π/2) Q, δ̂_j = x_j + a_j sin(ω_j t + π/2), with Q piecewise
/// constant over each cycle, so ∫ sin(ω t − π/2) dt over [t0, t1] = (sin ω t0 − sin ω t1)/ω.
#[derive(Clone, Copy, Debug)]
pub struct LearningLaw {
    pub nominal: [f64; 4],
    pub amplitudes: [f64; 4],
    pub frequencies: [f64; 4],
    /// mes_integration = 1: cycle I is integrated with Q(I − 1) (Q(0) = 0); 2: with Q(I).
    pub held_q: bool,
    pub schedule: bool,
    pub safeguard: bool,
    pub cycle_time: f64,
}

/// What the law prescribes for one cycle.
#[derive(Clone, Copy, Debug)]
pub struct Prescribed {
    pub candidate: [f64; 4],
    pub applied: [f64; 4],
    pub rejected: bool,
    pub level: u8,
}

/// Routh–Hurwitz for s³ − K3 s² − K2 s − K1, and k > 0.
pub fn admissible(g: &[f64; 4]) -> bool {
    let (a2, a1, a0) = (-g[2], -g[1], -g[0]);
    a2 > 0.0 && a0 > 0.0 && a2 * a1 > a0 && g[3] > 0.0
}

impl LearningLaw {
    /// The paper's parameters (the controller's start values).
    pub fn paper(held_q: bool) -> LearningLaw {
        LearningLaw {
            nominal: [-500.0, -125.0, -26.0, 1.0],
            amplitudes: [200.0, 120.0, 20.0, 0.2],
            frequencies: [7.5, 5.3, 5.1, 6.1],
            held_q,
            schedule: true,
            safeguard: true,
            cycle_time: 1.0,
        }
    }

    /// The gains of cycles 1 ..= qs.len() + 1 when cycle I cost qs[I − 1] and ended at I·t_f.
    pub fn prescribe(&self, qs: &[f64]) -> Vec<Prescribed> {
        let ends: Vec<f64> = (1..=qs.len()).map(|n| n as f64 * self.cycle_time).collect();
        self.prescribe_at(qs, &ends)
    }

    /// The same with the cycle-end times given (a master's accumulated time).
    pub fn prescribe_at(&self, qs: &[f64], ends: &[f64]) -> Vec<Prescribed> {
        assert_eq!(qs.len(), ends.len());
        let mut x = [0.0; 4];
        let mut level = 0u8;
        let mut q1: Option<f64> = None;
        let amp = |level: u8, q1: Option<f64>| {
            let f = match (level, q1) {
                (1, Some(q)) => q / 2.0,
                (2, Some(q)) => q / 3.0,
                _ => 1.0,
            };
            self.amplitudes.map(|a| a * f)
        };
        let mut out: Vec<Prescribed> = Vec::new();
        let mut applied = self.nominal;
        let mut push =
            |t: f64, x: &[f64; 4], level: u8, q1: Option<f64>, out: &mut Vec<Prescribed>| {
                let a = amp(level, q1);
                let candidate: [f64; 4] = std::array::from_fn(|j| {
                    self.nominal[j] + x[j] + a[j] * (self.frequencies[j] * t).cos()
                });
                let rejected = self.safeguard && !admissible(&candidate);
                if !rejected {
                    applied = candidate;
                }
                out.push(Prescribed {
                    candidate,
                    applied,
                    rejected,
                    level,
                });
            };
        push(0.0, &x, level, q1, &mut out);
        for (n, &q) in qs.iter().enumerate() {
            let (t0, t1) = (if n == 0 { 0.0 } else { ends[n - 1] }, ends[n]);
            let q_used = if self.held_q {
                if n == 0 {
                    0.0
                } else {
                    qs[n - 1]
                }
            } else {
                q
            };
            let a = amp(level, q1);
            for j in 0..4 {
                let w = self.frequencies[j];
                x[j] += a[j] * q_used * ((w * t0).sin() - (w * t1).sin()) / w;
            }
            let first = *q1.get_or_insert(q);
            if self.schedule {
                let l = if q <= first / 3.0 {
                    2
                } else if q <= first / 2.0 {
                    1
                } else {
                    0
                };
                level = level.max(l);
            }
            push(t1, &x, level, q1, &mut out);
        }
        out
    }
}

/// |a − b| ≤ tol · scale for every component, with scale = max(|b_j|, floor_j).
pub fn assert_close(what: &str, a: &[f64; 4], b: &[f64; 4], tol: f64, floor: &[f64; 4]) {
    for j in 0..4 {
        let scale = b[j].abs().max(floor[j]);
        assert!(
            (a[j] - b[j]).abs() <= tol * scale,
            "{what}: component {j}: {} vs {} (tolerance {tol:e} of {scale})",
            a[j],
            b[j]
        );
    }
}

impl Loop {
    pub fn level(&self) -> u8 {
        self.controller.values().i(cvr::AMPLITUDE_LEVEL) as u8
    }

    pub fn rejected(&self) -> bool {
        self.controller.values().b(cvr::GAINS_REJECTED)
    }
}
