//! The cycle-to-cycle bookkeeping shared by the controller FMU and the monolithic reference:
//! which gains each cycle runs with (eq. `gains_update`, `estimated_para`), the costs and
//! counters the FMU outputs, and P for the gains in force. The learning law proposes
//! ([`crate::learners`]), the safeguard decides ([`crate::safeguard`]).

use std::sync::Mutex;

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::cost::CostError;
use crate::gains::{lyapunov_p, Gains};
use crate::learners::LearningLaw;
use crate::refusal::Refusal;
use crate::safeguard::{Admission, Safeguard, SafeguardMode};
use crate::settings::Settings;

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
    law: LearningLaw,
    safeguard: Safeguard,
    applied: Gains,
    candidate: Gains,
    rejected: bool,
    rejections: u32,
    iterations: u32,
    q_last: Option<f64>,
    q_first: Option<f64>,
    /// P for the applied gains, column-major.
    p: [f64; 9],
    /// How far toward its candidate the safeguard moved this cycle's gains (1: the candidate
    /// itself; 0: the last applied gains kept).
    fraction: f64,
}

/// Learners already made, by the exact settings and start time they were made for (see
/// [`Learner::new`]); the most recent last.
static MADE: Mutex<Vec<(String, Learner)>> = Mutex::new(Vec::new());

/// How many learners [`MADE`] keeps.
const MADE_KEPT: usize = 4;

/// The key of a learner in [`MADE`].
fn made_key(settings: &Settings, t0: f64) -> String {
    format!("{settings:?} {t0:?}")
}

impl Learner {
    /// The learner of `settings` at the start of the first cycle (time t0).
    ///
    /// Making one is deterministic and costs up to about 30 predicted cycles when the learning
    /// law proposes first gains (the safeguard's verdict on them, [`Safeguard::admit`]: 3–30 ms),
    /// and every fmi2Instantiate, fmi2Reset and initialization makes one, mostly from the same
    /// settings (the start values, or the master's parameters again). So the last few are kept,
    /// keyed by the settings and t0 written out in full (`Debug` writes every finite float so
    /// that it reads back to the same bits, -0.0 and the infinities told apart too), and a
    /// learner made before is handed out as a copy: bit for bit what making it again gives.
    /// Every NaN is written `NaN` whatever its bits, so settings with a NaN are made anew (the
    /// FMUs refuse non-finite values; only the Rust API can pass one).
    pub fn new(settings: &Settings, t0: f64) -> Result<Learner, String> {
        let key = made_key(settings, t0);
        if key.contains("NaN") {
            return Learner::make(settings, t0);
        }
        let lock = || MADE.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        if let Some((_, learner)) = lock().iter().find(|(k, _)| *k == key) {
            return Ok(learner.clone());
        }
        let learner = Learner::make(settings, t0)?;
        let mut kept = lock();
        kept.retain(|(k, _)| *k != key);
        if kept.len() >= MADE_KEPT {
            kept.remove(0);
        }
        kept.push((key, learner.clone()));
        Ok(learner)
    }

    /// [`Learner::new`], made anew.
    fn make(settings: &Settings, t0: f64) -> Result<Learner, String> {
        let nominal = settings.nominal;
        nominal
            .admissibility()
            .map_err(|why| format!("nominal gains {nominal:?}: {why}"))?;
        let p = lyapunov_p(&nominal).ok_or("no Lyapunov matrix for the nominal gains")?;
        let margin = settings.safeguard.map_or(0.0, |s| s.sampled_margin);
        let safeguard = Safeguard::new(&settings.model, &settings.reference, margin)?;
        let law = settings.law(t0)?;
        let first = law.learner().and_then(|l| l.first(t0));
        let mut learner = Learner {
            law,
            safeguard,
            applied: nominal,
            candidate: nominal,
            rejected: false,
            rejections: 0,
            iterations: 0,
            q_last: None,
            q_first: None,
            p: p.as_slice().try_into().expect("3x3"),
            fraction: 1.0,
        };
        if let Some(first) = first {
            // A refusal keeps the nominal gains (in every safeguard mode: cycle 1 then measures
            // the nominal loop, whose Q(1) the paper's amplitude schedule scales by; projecting
            // the printed first gains instead made Q(1) 8 times larger in the paper's regime and
            // the schedule's amplitudes with it); it is reported in the outputs.
            let _ = learner.install(settings, first, SafeguardMode::Keep);
        }
        Ok(learner)
    }

    /// Apply `candidate`, or what the safeguard makes of it in `mode` (`Err`: why the
    /// candidate itself was refused).
    fn install(
        &mut self,
        settings: &Settings,
        candidate: Gains,
        mode: SafeguardMode,
    ) -> Result<(), Refusal> {
        self.candidate = candidate;
        let admission = match settings.safeguard_context() {
            None => Admission::accepted(candidate),
            Some(ctx) => {
                let centre = self.law.centre();
                self.safeguard
                    .admit(&ctx, mode, candidate, centre, &self.applied)
            }
        };
        self.rejected = admission.refused.is_some();
        self.fraction = admission.fraction;
        if let (Some(m), Some(l)) = (admission.centre, self.law.learner_mut()) {
            l.pull_centre(&m.gains, m.which);
        }
        if let Some(g) = admission.applied {
            self.apply(g);
        }
        match admission.refused {
            Some(why) => {
                self.rejections += 1;
                Err(why)
            }
            None => Ok(()),
        }
    }

    fn apply(&mut self, gains: Gains) {
        if gains != self.applied {
            // P is recomputed only when the gains change. No unique P exists only for gains
            // with λi + λj = 0, which the safeguard excludes; without it the previous P stays.
            if let Some(p) = lyapunov_p(&gains) {
                self.p = p.as_slice().try_into().expect("3x3");
            }
            self.applied = gains;
            self.safeguard.installed();
        }
    }

    /// The plant's reset state (x, v) for the envelope (default: the plant's start values).
    pub fn set_reset(&mut self, x: f64, v: f64) {
        self.safeguard.set_reset(x, v);
    }

    /// How far toward the candidate this cycle's gains are (1 the candidate, 0 the last kept).
    pub fn fraction(&self) -> f64 {
        self.fraction
    }

    /// A learner restored from outside, against the one its settings make: the law and its
    /// box, the safeguard's limit and state, the counters and costs consistent, P the
    /// Lyapunov matrix of the applied gains, and the applied gains through the safeguard for
    /// the step they were installed at (the documentation says non-admissible gains are never
    /// applied).
    pub fn check_restored(&self, settings: &Settings) -> Result<(), String> {
        let fresh = Learner::new(settings, 0.0)?;
        self.safeguard.check_restored(&fresh.safeguard)?;
        self.law.check_restored(&fresh.law, self.iterations)?;
        if let Some(l) = self.law.learner() {
            l.check_runs_with(&self.applied)?;
        }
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
        // The best cycle: one per finished cycle, no dearer than the first and the last.
        let first = self.safeguard.first().map(|b| b.q.to_bits());
        if first != self.q_first.map(f64::to_bits) {
            return Err(format!(
                "the safeguard's cycle 1 cost {first:?} is not Q(1) = {:?}",
                self.q_first
            ));
        }
        let best = self.safeguard.best().map(|b| b.q);
        if best.is_some() != (n > 0)
            || best.is_some_and(|b| {
                self.q_first.is_some_and(|q| b > q) || self.q_last.is_some_and(|q| b > q)
            })
        {
            return Err(format!(
                "best cycle cost {best:?} with Q(1) = {:?}, last Q = {:?} after {n} cycles",
                self.q_first, self.q_last
            ));
        }
        if !self.candidate.as_array().iter().all(|g| g.is_finite()) {
            return Err(format!("candidate gains {:?}", self.candidate));
        }
        if !(0.0..=1.0).contains(&self.fraction) {
            return Err(format!("gains fraction {}", self.fraction));
        }
        let a = &self.applied;
        if settings.safeguard.is_some() {
            self.safeguard.check_in_force(a)?;
        } else if !a.as_array().iter().all(|g| g.is_finite()) {
            return Err(format!("applied gains {a:?}"));
        }
        if self.law == LearningLaw::Passive && *a != settings.nominal {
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
        settings: &Settings,
        t: f64,
        q: f64,
        step: Option<f64>,
    ) -> Result<CycleOutcome, CostError> {
        let q = CostError::check(q)?;
        if settings.safeguard.is_some() {
            self.safeguard.set_step(step);
        }
        self.iterations += 1;
        self.q_last = Some(q);
        self.q_first.get_or_insert(q);
        // The gains in force ran the cycle that cost q: the cost bound's reference if cheapest.
        self.safeguard.observe_cost(&self.applied, q);
        let limit = *self.safeguard.limit();
        let applicable = |g: &Gains| limit.applicability(g).is_ok();
        let candidate = match self.law.learner_mut() {
            Some(l) => Some(l.next(t, q, &applicable)?),
            None => None,
        };
        let refused = match candidate {
            Some(c) => self.install(settings, c, settings.safeguard_mode()).err(),
            None => None,
        };
        if let (Some(_), Some(l)) = (candidate, self.law.learner_mut()) {
            l.runs_with(&self.applied);
        }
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
    pub fn observe_step(&mut self, settings: &Settings, h: f64) -> Result<(), Refusal> {
        if settings.safeguard.is_none() {
            return Ok(());
        }
        self.safeguard.observe_step(h, &self.applied)
    }

    /// Gains set from outside for the next cycle (external-gains mode), through the
    /// safeguard; `Err` if they are not applied.
    pub fn apply_external(&mut self, settings: &Settings, gains: Gains) -> Result<(), Refusal> {
        self.install(settings, gains, settings.safeguard_mode())
    }

    /// Whether the law takes its gains from outside.
    pub fn is_external(&self) -> bool {
        self.law == LearningLaw::External
    }

    /// The dither-free centre of the learning laws; the applied gains otherwise.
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

    /// The learning law's amplitude schedule level (0 for laws without one).
    pub fn amplitude_level(&self) -> u8 {
        self.law.amplitude_level()
    }

    pub fn p(&self) -> Matrix3<f64> {
        Matrix3::from_column_slice(&self.p)
    }

    /// The safeguard's state (its sampled-data limit, for the tests and the log).
    pub fn safeguard(&self) -> &Safeguard {
        &self.safeguard
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::settings_with;

    #[test]
    fn a_learner_made_before_is_what_making_it_again_gives() {
        // More keys than are kept, each asked for twice: made, then (if still kept) copied.
        let mut asked = vec![];
        for learner in 1..=3 {
            for t0 in [0.0, -0.0, 0.25] {
                asked.push((settings_with("learner", learner), t0));
            }
        }
        for round in 0..2 {
            for (settings, t0) in &asked {
                let made = Learner::make(settings, *t0).unwrap();
                assert_eq!(Learner::new(settings, *t0).unwrap(), made, "round {round}");
                assert_eq!(
                    Learner::new(settings, *t0).unwrap(),
                    made,
                    "round {round}, again"
                );
                // The restored-state check compares the serialized form: the copy is the same.
                assert_eq!(
                    serde_json::to_string(&Learner::new(settings, *t0).unwrap()).unwrap(),
                    serde_json::to_string(&made).unwrap()
                );
            }
        }
        assert!(MADE.lock().unwrap().len() <= MADE_KEPT);
    }

    #[test]
    fn a_restored_learner_3_must_run_the_gains_in_force() {
        let settings = settings_with("learner", 3);
        let mut l = Learner::new(&settings, 0.0).unwrap();
        l.finish_cycle(&settings, 1.0, 74.0, Some(5e-4)).unwrap();
        assert_eq!(l.check_restored(&settings), Ok(()));
        let mut tampered = l.clone();
        match &mut tampered.law {
            LearningLaw::WindowLs(ls) => ls.applied = [0.1, 0.1, 0.1, 0.1],
            other => panic!("learner 3 expected, got {other:?}"),
        }
        let why = tampered.check_restored(&settings).unwrap_err();
        assert!(why.contains("running theta"), "{why}");
    }

    #[test]
    fn settings_with_a_nan_are_not_kept() {
        let mut s = settings_with("learner", 1);
        s.mes.amplitudes[0] = f64::NAN;
        assert!(made_key(&s, 0.0).contains("NaN"));
        let _ = Learner::new(&s, 0.0);
        assert!(!MADE.lock().unwrap().iter().any(|(k, _)| k.contains("NaN")));
    }

    #[test]
    fn the_key_tells_every_finite_float_apart() {
        let s = settings_with("learner", 1);
        assert_ne!(made_key(&s, 0.0), made_key(&s, -0.0));
        let mut t = s;
        t.model.delta_stiffness_max = f64::from_bits(s.model.delta_stiffness_max.to_bits() + 1);
        assert_ne!(made_key(&s, 0.0), made_key(&t, 0.0));
        t.model.delta_stiffness_max = f64::INFINITY;
        let mut u = s;
        u.model.delta_stiffness_max = f64::NEG_INFINITY;
        assert_ne!(made_key(&t, 0.0), made_key(&u, 0.0));
        assert_eq!(
            made_key(&s, 0.0),
            made_key(&settings_with("learner", 1), 0.0)
        );
    }
}
