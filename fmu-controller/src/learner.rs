//! The cycle-to-cycle logic shared by the controller FMU and the monolithic reference: which
//! gains each cycle runs with (eq. `gains_update`, `estimated_para`), the safeguard, and P.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::cost::Cost;
use crate::cycle_es::{Coords, CycleEs, CycleEsParams};
use crate::gains::{lyapunov_p, Gains, SampledLimit};
use crate::law::NominalModel;
use crate::mes::{Mes, MesParams};
use crate::reference::Reference;
use crate::window_ls::{WindowLs, WindowLsParams};

/// Everything fixed for a run (the controller FMU's parameters).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub model: NominalModel,
    pub reference: Reference,
    pub nominal: Gains,
    pub cost: Cost,
    pub learning: bool,
    pub mes: MesParams,
    /// Never apply gains that are not admissible (non-Hurwitz or k ≤ 0): keep the last
    /// applied ones instead.
    pub safeguard: bool,
    /// The safeguard also refuses gains whose fastest error pole (robust term at its bound)
    /// times the communication step exceeds this ([`SampledLimit`]); 0: Routh–Hurwitz only.
    pub sampled_margin: f64,
    /// Which learner tunes the gains, and the external-gains mode (issue 6).
    pub tuner: TunerSettings,
}

/// The learning law: the paper's (default) or one of the normalised per-cycle learners.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LearnerKind {
    /// Eq. `partial_para_estimat` with the amplitude schedule ([`Mes`]).
    Paper,
    /// Per-cycle extremum seeking in normalised coordinates ([`CycleEs`]).
    CycleEs,
    /// Window least squares with orthogonal dithers and a trust region ([`WindowLs`]).
    WindowLs,
}

impl LearnerKind {
    /// The value of the `learner` parameter: 1 paper, 2 per-cycle ES, 3 window least squares.
    pub fn from_code(code: i32) -> Option<LearnerKind> {
        match code {
            1 => Some(LearnerKind::Paper),
            2 => Some(LearnerKind::CycleEs),
            3 => Some(LearnerKind::WindowLs),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TunerSettings {
    pub kind: LearnerKind,
    /// Box of θ = ln(K / K_nominal) for the normalised learners.
    pub theta_min: [f64; 4],
    pub theta_max: [f64; 4],
    pub cycle_es: CycleEsParams,
    pub window_ls: WindowLsParams,
    /// Gains come from outside (`K1_external`..`k_external`) at every cycle start, through
    /// the safeguard; the learner does not learn.
    pub external: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Tuner {
    CycleEs(CycleEs),
    WindowLs(WindowLs),
}

/// What the end of a cycle did.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleOutcome {
    pub q: f64,
    pub candidate: Gains,
    pub applied: Gains,
    /// Why the candidate was not applied (safeguard), if it was not.
    pub rejected: Option<String>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Learner {
    pub settings: Settings,
    mes: Mes,
    applied: Gains,
    candidate: Gains,
    rejected: bool,
    rejections: u32,
    iterations: u32,
    q_last: Option<f64>,
    q_first: Option<f64>,
    /// P for the applied gains, column-major.
    p: [f64; 9],
    tuner: Option<Tuner>,
    /// The sampled-data limit, with the step of the last finished cycle.
    limit: SampledLimit,
}

impl Learner {
    /// The learner at the start of the first cycle (time t0): with learning, the first gains
    /// are nominal + δ̂(t0).
    pub fn new(settings: Settings, t0: f64) -> Result<Learner, String> {
        if let Some(why) = settings.nominal.why_not_admissible() {
            return Err(format!("nominal gains {:?}: {why}", settings.nominal));
        }
        let p = lyapunov_p(&settings.nominal).ok_or("no Lyapunov matrix for the nominal gains")?;
        let t = settings.tuner;
        let limit = SampledLimit {
            margin: settings.sampled_margin,
            bound: settings.model.largest_bound(&settings.reference),
            step: None,
        };
        if !limit.bound.is_finite() {
            return Err(format!(
                "the uncertainty bound along the reference, (delta_stiffness_max |v_ref| + delta_damping_max |a_ref|)/m, is {}: check delta_*_max, stroke and cycle_time",
                limit.bound
            ));
        }
        if !(settings.sampled_margin >= 0.0 && settings.sampled_margin.is_finite()) {
            return Err(format!(
                "sampled_margin = {} must be finite and >= 0",
                settings.sampled_margin
            ));
        }
        let tuner = match t.kind {
            _ if !settings.learning || t.external => None,
            LearnerKind::Paper => None,
            kind => {
                let coords = Coords::new(&settings.nominal, t.theta_min, t.theta_max)?;
                Some(match kind {
                    LearnerKind::CycleEs => Tuner::CycleEs(CycleEs::new(t.cycle_es, coords)?),
                    _ => Tuner::WindowLs(WindowLs::new(t.window_ls, coords)?),
                })
            }
        };
        let mut learner = Learner {
            settings,
            mes: Mes::new(settings.mes, t0),
            applied: settings.nominal,
            candidate: settings.nominal,
            rejected: false,
            rejections: 0,
            iterations: 0,
            q_last: None,
            q_first: None,
            p: p.as_slice().try_into().expect("3x3"),
            tuner,
            limit,
        };
        if settings.learning && !t.external && t.kind == LearnerKind::Paper {
            let delta = learner.mes.estimate(t0);
            learner.install(learner.offset(delta));
        }
        Ok(learner)
    }

    fn offset(&self, delta: [f64; 4]) -> Gains {
        let n = self.settings.nominal.as_array();
        Gains::from_array([
            n[0] + delta[0],
            n[1] + delta[1],
            n[2] + delta[2],
            n[3] + delta[3],
        ])
    }

    /// Apply `candidate` unless the safeguard refuses it; returns the refusal reason.
    fn install(&mut self, candidate: Gains) -> Option<String> {
        self.candidate = candidate;
        let why = candidate.why_not_applicable(&self.limit);
        let refuse = self.settings.safeguard && why.is_some();
        self.rejected = refuse;
        if refuse {
            self.rejections += 1;
            return why;
        }
        if candidate != self.applied {
            // P is recomputed only when the gains change. No unique P exists only for gains
            // with λi + λj = 0, which the safeguard excludes; without it the previous P stays.
            if let Some(p) = lyapunov_p(&candidate) {
                self.p = p.as_slice().try_into().expect("3x3");
            }
            self.applied = candidate;
        }
        None
    }

    /// The cycle that ends at FMU time `t` cost `q`: advance the MES and choose the gains of
    /// the next cycle. `step` is the communication step the controller is sampled with (None
    /// in continuous time): the safeguard's sampled-data limit uses it. A cost that is not a
    /// finite non-negative number is refused and changes nothing (checked here, before any
    /// state changes: the MES refuses negative costs too).
    pub fn finish_cycle(
        &mut self,
        t: f64,
        q: f64,
        step: Option<f64>,
    ) -> Result<CycleOutcome, String> {
        if !(q.is_finite() && q >= 0.0) {
            return Err(format!(
                "cycle cost Q = {q} is not a finite non-negative number; gains and learner unchanged"
            ));
        }
        if self.settings.safeguard {
            self.limit.step = step;
        }
        self.iterations += 1;
        self.q_last = Some(q);
        self.q_first.get_or_insert(q);
        let mut rejected = None;
        if let Some(tuner) = self.tuner.as_mut() {
            let coords = match tuner {
                Tuner::CycleEs(es) => &mut es.coords,
                Tuner::WindowLs(ls) => &mut ls.coords,
            };
            coords.limit = self.limit;
            let coords = *coords;
            let theta = match tuner {
                Tuner::CycleEs(es) => es.finish_cycle(q),
                Tuner::WindowLs(ls) => ls.finish_cycle(q),
            };
            rejected = self.install(coords.gains(&theta));
        } else if self.settings.learning && !self.settings.tuner.external {
            let delta = self.mes.finish_cycle(t, q)?;
            rejected = self.install(self.offset(delta));
        }
        Ok(CycleOutcome {
            q,
            candidate: self.candidate,
            applied: self.applied,
            rejected,
        })
    }

    pub fn gains(&self) -> &Gains {
        &self.applied
    }

    /// The communication step, seen at a doStep. The first one makes the sampled-data limit
    /// known before any cycle ends: returns why the gains in force (applied at
    /// initialization) would not pass it, if so. They stay until the cycle ends (a cycle's
    /// gains never change within it); the caller logs the reason.
    pub fn observe_step(&mut self, h: f64) -> Option<String> {
        if !self.settings.safeguard || self.limit.step.is_some() {
            return None;
        }
        self.limit.step = Some(h);
        self.limit.why_not(&self.applied)
    }

    /// Gains set from outside for the next cycle (external-gains mode), through the
    /// safeguard; returns the refusal reason if they are not applied.
    pub fn apply_external(&mut self, gains: Gains) -> Option<String> {
        self.install(gains)
    }

    /// The dither-free centre of the normalised learners; the applied gains otherwise.
    pub fn centre(&self) -> Gains {
        match &self.tuner {
            Some(Tuner::CycleEs(es)) => es.coords.gains(&es.centre),
            Some(Tuner::WindowLs(ls)) => ls.coords.gains(&ls.centre),
            None => self.applied,
        }
    }

    pub fn candidate(&self) -> &Gains {
        &self.candidate
    }

    /// Was the current cycle's candidate refused by the safeguard?
    pub fn rejected(&self) -> bool {
        self.rejected
    }

    /// Number of cycles whose candidate gains the safeguard refused.
    pub fn rejections(&self) -> u32 {
        self.rejections
    }

    /// Finished cycles.
    pub fn iterations(&self) -> u32 {
        self.iterations
    }

    pub fn q_last(&self) -> Option<f64> {
        self.q_last
    }

    pub fn q_first(&self) -> Option<f64> {
        self.q_first
    }

    pub fn schedule_level(&self) -> u8 {
        self.mes.level
    }

    pub fn p(&self) -> Matrix3<f64> {
        Matrix3::from_column_slice(&self.p)
    }
}
