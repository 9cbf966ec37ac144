//! The cycle-to-cycle logic shared by the controller FMU and the monolithic reference: which
//! gains each cycle runs with (eq. `gains_update`, `estimated_para`), the safeguard, and P.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::coords::Coords;
use crate::cycle_es::CycleEs;
use crate::gains::{lyapunov_p, Gains, Refusal, SampledLimit};
use crate::mes::Mes;
use crate::settings::{LearnerKind, Settings};
use crate::window_ls::WindowLs;

/// The learning law that proposes each cycle's gains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Law {
    /// No learning (`learning` false): the nominal gains every cycle.
    Passive,
    /// The gains come from outside (`external_gains`, whatever `learning` says), applied at
    /// initialization and at every cycle start.
    External,
    /// Eq. `partial_para_estimat` with the amplitude schedule: gains = nominal + δ̂ at each
    /// cycle start.
    Paper(Mes),
    /// A per-cycle learner in the normalised coordinates θ = ln(K/K_nominal).
    Normalised(Normalised),
}

/// Learners 2 and 3 (one shape: [`NormalisedLearner`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Normalised {
    CycleEs(CycleEs),
    WindowLs(WindowLs),
}

/// What learners 2 and 3 do at a cycle end, in θ.
pub trait NormalisedLearner {
    /// Their box and its admissibility test (the learner keeps the sampled-data limit in it).
    fn coords_mut(&mut self) -> &mut Coords;
    /// The finished cycle's cost (finite, ≥ 0): θ of the next cycle (admissible).
    fn finish_cycle(&mut self, q: f64) -> [f64; 4];
    /// The dither-free centre.
    fn centre(&self) -> [f64; 4];
    fn coords(&self) -> &Coords;
}

impl Normalised {
    /// The one dispatch over the normalised learners.
    fn learner(&mut self) -> &mut dyn NormalisedLearner {
        match self {
            Normalised::CycleEs(es) => es,
            Normalised::WindowLs(ls) => ls,
        }
    }

    fn learner_ref(&self) -> &dyn NormalisedLearner {
        match self {
            Normalised::CycleEs(es) => es,
            Normalised::WindowLs(ls) => ls,
        }
    }

    /// The running state of a restored learner: its counter the number of finished cycles,
    /// its centre and applied θ inside the box, its step sizes positive.
    fn check_state(&self, c: &Coords, iterations: u32) -> Result<(), String> {
        let inside = |what: &str, th: &[f64; 4]| {
            if (0..4).all(|j| th[j] >= c.lo[j] && th[j] <= c.hi[j]) {
                Ok(())
            } else {
                Err(format!(
                    "the learner's {what} θ = {th:?} is outside its box"
                ))
            }
        };
        let (i, centre, applied, scale, name) = match self {
            Normalised::CycleEs(es) => (es.i, es.centre, es.applied, es.a, "dither amplitude"),
            Normalised::WindowLs(ls) => (ls.i, ls.centre, ls.applied, ls.rho, "trust radius"),
        };
        // Learner 2 moves its dither every cycle; learner 3 not on its probe cycle.
        let exact = matches!(self, Normalised::CycleEs(_));
        if i > iterations || (exact && i != iterations) {
            return Err(format!(
                "the learner counts {i} cycles, the controller {iterations}"
            ));
        }
        inside("centre", &centre)?;
        inside("applied", &applied)?;
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(format!("the learner's {name} = {scale}"));
        }
        Ok(())
    }
}

/// A cycle cost that cannot be learned from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostError {
    pub q: f64,
}

impl std::fmt::Display for CostError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "cycle cost Q = {} is not a finite non-negative number; gains and learner unchanged",
            self.q
        )
    }
}

impl Law {
    /// The law the settings choose, at the start of the first cycle (time t0).
    pub fn new(settings: &Settings, t0: f64) -> Result<Law, String> {
        let t = &settings.tuner;
        Ok(if t.external {
            Law::External
        } else if !settings.learning {
            Law::Passive
        } else {
            match t.kind {
                LearnerKind::Paper => Law::Paper(Mes::new(settings.mes, t0)),
                kind => {
                    let coords = Coords::new(&settings.nominal, t.theta_min, t.theta_max)?;
                    Law::Normalised(match kind {
                        LearnerKind::CycleEs => {
                            Normalised::CycleEs(CycleEs::new(t.cycle_es, coords)?)
                        }
                        _ => Normalised::WindowLs(WindowLs::new(t.window_ls, coords)?),
                    })
                }
            }
        })
    }

    /// A restored law: the same kind, parameters and box as the settings make (`fresh`), its
    /// state within them after `iterations` finished cycles.
    fn check_against(&self, fresh: &Law, iterations: u32) -> Result<(), String> {
        match (self, fresh) {
            (Law::Passive, Law::Passive) | (Law::External, Law::External) => Ok(()),
            (Law::Paper(m), Law::Paper(f)) => {
                if m.params != f.params {
                    return Err("the MES parameters are not the settings'".into());
                }
                if m.level > 2 || (m.level > 0 && m.q_first.is_none()) {
                    return Err(format!(
                        "amplitude schedule level {} with Q(1) = {:?}",
                        m.level, m.q_first
                    ));
                }
                if m.q_first.is_some() != (iterations > 0) {
                    return Err(format!(
                        "the MES has Q(1) = {:?} after {iterations} cycles",
                        m.q_first
                    ));
                }
                if !(m.t.is_finite() && m.q_held.is_finite() && m.q_held >= 0.0) {
                    return Err(format!("MES time {} and held Q {}", m.t, m.q_held));
                }
                Ok(())
            }
            (Law::Normalised(n), Law::Normalised(f)) => {
                let (l, fl) = (n.learner_ref(), f.learner_ref());
                let (c, fc) = (l.coords(), fl.coords());
                if c.nominal != fc.nominal || c.lo != fc.lo || c.hi != fc.hi {
                    return Err("the learner's box is not the settings'".into());
                }
                n.check_state(c, iterations)
            }
            _ => Err("the learning law is not the one the settings choose".into()),
        }
    }

    /// The gains of the first cycle, if the law proposes them (the paper's: nominal + δ̂(t0)).
    fn first(&self, nominal: &Gains, t0: f64) -> Option<Gains> {
        match self {
            Law::Paper(mes) => Some(offset(nominal, mes.estimate(t0))),
            _ => None,
        }
    }

    /// The cycle that ended at FMU time `t` cost `q`: the candidate gains of the next cycle,
    /// if the law proposes any.
    fn next(
        &mut self,
        nominal: &Gains,
        t: f64,
        q: f64,
        limit: SampledLimit,
    ) -> Result<Option<Gains>, CostError> {
        Ok(match self {
            Law::Passive | Law::External => None,
            Law::Paper(mes) => Some(offset(nominal, mes.finish_cycle(t, q)?)),
            Law::Normalised(n) => {
                let l = n.learner();
                l.coords_mut().limit = limit;
                let theta = l.finish_cycle(q);
                Some(l.coords().gains(&theta))
            }
        })
    }

    /// The dither-free centre of the normalised learners.
    fn centre(&self) -> Option<Gains> {
        match self {
            Law::Normalised(n) => {
                let l = n.learner_ref();
                Some(l.coords().gains(&l.centre()))
            }
            _ => None,
        }
    }

    /// The paper's amplitude schedule level (0 for the other laws).
    fn schedule_level(&self) -> u8 {
        match self {
            Law::Paper(mes) => mes.level,
            _ => 0,
        }
    }
}

fn offset(nominal: &Gains, delta: [f64; 4]) -> Gains {
    let n = nominal.as_array();
    Gains::from_array(std::array::from_fn(|j| n[j] + delta[j]))
}

/// What the end of a cycle did.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleOutcome {
    pub q: f64,
    pub candidate: Gains,
    pub applied: Gains,
    /// Why the candidate was not applied (safeguard), if it was not.
    pub refused: Option<Refusal>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Learner {
    pub settings: Settings,
    law: Law,
    applied: Gains,
    candidate: Gains,
    rejected: bool,
    rejections: u32,
    iterations: u32,
    q_last: Option<f64>,
    q_first: Option<f64>,
    /// P for the applied gains, column-major.
    p: [f64; 9],
    /// The sampled-data limit, with the step of the last finished cycle.
    limit: SampledLimit,
    /// The step the sampled-data limit had when the applied gains were installed (None:
    /// installed at initialization, before any step).
    #[serde(default)]
    installed_at: Option<f64>,
}

impl Learner {
    /// The learner at the start of the first cycle (time t0).
    pub fn new(settings: Settings, t0: f64) -> Result<Learner, String> {
        settings
            .nominal
            .admissibility()
            .map_err(|why| format!("nominal gains {:?}: {why}", settings.nominal))?;
        let p = lyapunov_p(&settings.nominal).ok_or("no Lyapunov matrix for the nominal gains")?;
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
        let law = Law::new(&settings, t0)?;
        let mut learner = Learner {
            settings,
            applied: settings.nominal,
            candidate: settings.nominal,
            rejected: false,
            rejections: 0,
            iterations: 0,
            q_last: None,
            q_first: None,
            p: p.as_slice().try_into().expect("3x3"),
            limit,
            installed_at: None,
            law,
        };
        if let Some(first) = learner.law.first(&settings.nominal, t0) {
            // A refusal keeps the nominal gains; it is reported in the outputs.
            let _ = learner.install(first);
        }
        Ok(learner)
    }

    /// Apply `candidate` unless the safeguard refuses it (`Err`: the last applied gains stay).
    fn install(&mut self, candidate: Gains) -> Result<(), Refusal> {
        self.candidate = candidate;
        let verdict = candidate.applicability(&self.limit);
        let refuse = self.settings.safeguard && verdict.is_err();
        self.rejected = refuse;
        if refuse {
            self.rejections += 1;
            return verdict;
        }
        if candidate != self.applied {
            // P is recomputed only when the gains change. No unique P exists only for gains
            // with λi + λj = 0, which the safeguard excludes; without it the previous P stays.
            if let Some(p) = lyapunov_p(&candidate) {
                self.p = p.as_slice().try_into().expect("3x3");
            }
            self.applied = candidate;
            self.installed_at = self.limit.step;
        }
        Ok(())
    }

    /// A learner restored from outside: its settings are those of its parameter values (the
    /// caller checks), and this checks the rest against them: the law and its box as the
    /// settings make them, the counters and costs consistent, P the Lyapunov matrix of the
    /// applied gains, and the applied gains through the safeguard for the step they were
    /// installed at (the documentation says non-admissible gains are never applied).
    pub fn check_restored(&self) -> Result<(), String> {
        let fresh = Learner::new(self.settings, 0.0)?;
        let l = &fresh.limit;
        if self.limit.margin.to_bits() != l.margin.to_bits()
            || self.limit.bound.to_bits() != l.bound.to_bits()
        {
            return Err(format!(
                "the sampled-data limit {:?} is not the settings' {:?}",
                self.limit, l
            ));
        }
        for (name, h) in [
            ("limit.step", self.limit.step),
            ("installed_at", self.installed_at),
        ] {
            if h.is_some_and(|h| !(h > 0.0 && h.is_finite())) {
                return Err(format!("{name} = {h:?}"));
            }
        }
        self.law.check_against(&fresh.law, self.iterations)?;
        let n = self.iterations;
        if self.rejections > n + 1 {
            return Err(format!("{} refusals in {n} cycles", self.rejections));
        }
        if self.q_last.is_some() != (n > 0) || self.q_first.is_some() != (n > 0) {
            return Err(format!(
                "costs {:?}, {:?} after {n} cycles",
                self.q_first, self.q_last
            ));
        }
        for q in [self.q_last, self.q_first].into_iter().flatten() {
            if !(q.is_finite() && q >= 0.0) {
                return Err(format!("cost Q = {q}"));
            }
        }
        if !self.candidate.as_array().iter().all(|g| g.is_finite()) {
            return Err(format!("candidate gains {:?}", self.candidate));
        }
        let a = &self.applied;
        if self.settings.safeguard {
            a.admissibility()
                .map_err(|why| format!("applied gains {a:?}: {why}"))?;
            let limit = SampledLimit {
                step: self.installed_at,
                ..self.limit
            };
            limit
                .check(a)
                .map_err(|why| format!("applied gains {a:?}: {why}"))?;
        } else if !a.as_array().iter().all(|g| g.is_finite()) {
            return Err(format!("applied gains {a:?}"));
        }
        if self.law == Law::Passive && *a != self.settings.nominal {
            return Err(format!(
                "applied gains {a:?} without learning are not the nominal ones"
            ));
        }
        if let Some(p) = lyapunov_p(a) {
            if p.as_slice()
                .iter()
                .zip(&self.p)
                .any(|(x, y)| x.to_bits() != y.to_bits())
            {
                return Err(format!(
                    "P {:?} is not the Lyapunov matrix of the applied gains {a:?}",
                    self.p
                ));
            }
        }
        Ok(())
    }

    /// The cycle that ends at FMU time `t` cost `q`: advance the law and choose the gains of
    /// the next cycle. `step` is the communication step the controller is sampled with (None
    /// in continuous time): the safeguard's sampled-data limit uses it. A cost that is not a
    /// finite non-negative number is refused and changes nothing.
    pub fn finish_cycle(
        &mut self,
        t: f64,
        q: f64,
        step: Option<f64>,
    ) -> Result<CycleOutcome, CostError> {
        if !(q.is_finite() && q >= 0.0) {
            return Err(CostError { q });
        }
        if self.settings.safeguard {
            self.limit.step = step;
        }
        self.iterations += 1;
        self.q_last = Some(q);
        self.q_first.get_or_insert(q);
        let nominal = self.settings.nominal;
        let refused = match self.law.next(&nominal, t, q, self.limit)? {
            Some(candidate) => self.install(candidate).err(),
            None => None,
        };
        Ok(CycleOutcome {
            q,
            candidate: self.candidate,
            applied: self.applied,
            refused,
        })
    }

    pub fn gains(&self) -> &Gains {
        &self.applied
    }

    /// The communication step, seen at a doStep. The first one makes the sampled-data limit
    /// known before any cycle ends: `Err` says why the gains in force (applied at
    /// initialization) would not pass it. They stay until the cycle ends (a cycle's gains never
    /// change within it); the caller logs the reason.
    pub fn observe_step(&mut self, h: f64) -> Result<(), Refusal> {
        if !self.settings.safeguard || self.limit.step.is_some() {
            return Ok(());
        }
        self.limit.step = Some(h);
        self.limit.check(&self.applied)
    }

    /// Gains set from outside for the next cycle (external-gains mode), through the
    /// safeguard; `Err` if they are not applied.
    pub fn apply_external(&mut self, gains: Gains) -> Result<(), Refusal> {
        self.install(gains)
    }

    /// Whether the law takes its gains from outside.
    pub fn is_external(&self) -> bool {
        self.law == Law::External
    }

    /// The dither-free centre of the normalised learners; the applied gains otherwise.
    pub fn centre(&self) -> Gains {
        self.law.centre().unwrap_or(self.applied)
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
        self.law.schedule_level()
    }

    pub fn p(&self) -> Matrix3<f64> {
        Matrix3::from_column_slice(&self.p)
    }
}
