//! The cycle-to-cycle logic shared by the controller FMU and the monolithic reference: which
//! gains each cycle runs with (eq. `gains_update`, `estimated_para`), the safeguard, and P.

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

use crate::coords::Coords;
use crate::cycle_es::CycleEs;
use crate::gains::{lyapunov_p, Gains, Refusal, SampledLimit};
use crate::mes::Mes;
use crate::settings::{Envelope, LearnerKind, SafeguardMode, Settings};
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

/// Bisections of the safeguard's projection: λ to 2⁻¹⁶, each costing a verdict (with the
/// envelope, up to a dozen predicted cycles of 0.1–1 ms). The applied point moves in steps of
/// 2⁻¹⁶ of the segment as the candidate moves: with 2⁻¹² a 6.6e-8 difference between two
/// masters' costs (libcosim's and ours) became a 1.3e-6 difference of the gains a cycle later;
/// 2⁻²⁴ cost 40 ms per learning cycle of paper.json at 5e-4 s against 4 ms for mode 1.
const PROJECTION_BISECTIONS: u32 = 16;
/// Safeguard mode 3: how far back toward its anchor a centre pulled inside the admissible set
/// is put, as a fraction of the anchor-to-boundary distance.
const CENTRE_BACKOFF: f64 = 0.1;
/// Safeguard mode 3: the smallest k of a centre or a candidate, as a fraction of the nominal k.
const K_FLOOR: f64 = 0.1;
/// Bisections for the softest plant between two envelope points where the gains in force pass
/// (to 2⁻²⁰ of the points' spacing, 4e-5 N/m at paper.json's: with 2⁻⁶, 0.6 N/m, gains 1e-8
/// apart moved that plant by a step and the next candidate's projection with it, 1.2e-5 of Q).
const ENVELOPE_BISECTIONS: u32 = 20;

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

    /// The dither-free centre: of the paper's law nominal + x (its integrator states), of the
    /// normalised learners their centre.
    fn centre(&self, nominal: &Gains) -> Option<Gains> {
        match self {
            Law::Paper(mes) => Some(offset(nominal, mes.x)),
            Law::Normalised(n) => {
                let l = n.learner_ref();
                Some(l.coords().gains(&l.centre()))
            }
            _ => None,
        }
    }

    /// Move the dither-free centre to `g` in the components `which` (the paper's law: its
    /// integrator states become g − nominal there, the others are left bit for bit; the
    /// normalised learners keep theirs, which their box already bounds).
    fn set_centre(&mut self, nominal: &Gains, g: &Gains, which: std::ops::Range<usize>) {
        if let Law::Paper(mes) = self {
            let (g, n) = (g.as_array(), nominal.as_array());
            for j in which {
                mes.x[j] = g[j] - n[j];
            }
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

/// The point a + l·(c − a) of the segment from `a` to `c`.
fn along(a: &Gains, c: &Gains, l: f64) -> Gains {
    let (a, c) = (a.as_array(), c.as_array());
    Gains::from_array(std::array::from_fn(|j| a[j] + l * (c[j] - a[j])))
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
    /// The plant's reset state (x, v) the envelope check predicts cycles from.
    #[serde(default = "default_reset")]
    reset: [f64; 2],
    /// How far toward its candidate the safeguard moved this cycle's gains (1: the candidate
    /// itself; 0: the last applied gains kept).
    #[serde(default = "one")]
    fraction: f64,
    /// The envelope's softest plants between points, per damping level (+1, −1) as a fraction
    /// of delta_stiffness_max: found by bisection for the gains in force when first needed and
    /// kept while the gains in force pass there (every gain applied since was held to it; see
    /// [`Learner::corners`]). Part of the state: a restored instance continues bit for bit.
    #[serde(default)]
    edges: [Option<f64>; 2],
}

fn default_reset() -> [f64; 2] {
    [fmu_plant::START.x, fmu_plant::START.v]
}

fn one() -> f64 {
    1.0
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
            reset: default_reset(),
            fraction: 1.0,
            edges: [None; 2],
            law,
        };
        if let Some(first) = learner.law.first(&settings.nominal, t0) {
            // A refusal keeps the nominal gains (in every safeguard mode: cycle 1 then measures
            // the nominal loop, whose Q(1) the paper's amplitude schedule scales by; projecting
            // the printed first gains instead made Q(1) 8 times larger in the paper's regime and
            // the schedule's amplitudes with it); it is reported in the outputs.
            let _ = learner.install_as(first, SafeguardMode::Keep);
        }
        Ok(learner)
    }

    /// The safeguard's verdict on gains: Routh–Hurwitz and k > 0, the sampled-data limit, then
    /// (if on) the physical envelope at the corners in `corners` (see [`Learner::corners`]).
    pub fn verdict(&self, gains: &Gains, corners: &[(f64, f64)]) -> Result<(), Refusal> {
        gains.applicability(&self.limit)?;
        if let Some(env) = &self.settings.envelope {
            for &c in corners {
                env.check_corner(&self.settings, gains, self.reset, c)?;
            }
        }
        Ok(())
    }

    /// The corners of the uncertainty bounds the envelope holds a candidate to: those where the
    /// gains in force keep the predicted cycle inside it. The plant runs with those gains, so a
    /// corner they already fail is not where it is (measured: the nominal gains close the gap
    /// in the predicted cycle at delta_stiffness = -158 N/m, and paper.json's bounds reach -316
    /// N/m); a candidate must not break the envelope where the gains in force keep it.
    ///
    /// Along each damping level, the points are in order of delta_stiffness: where the gains in
    /// force pass one point and fail the next softer one, the softest plant between where they
    /// still pass is found by bisection and added. A plant between two points is otherwise held
    /// to neither (measured: the campaign draw at delta_stiffness = -68 N/m, between the points
    /// at -39.5 and -79 N/m, closed the gap under projected gains that passed every point).
    ///
    /// The plant the gains in force run on lies where every gain applied so far kept it inside.
    /// The edge found for the first gains is therefore kept while the gains in force still pass
    /// there (they do by construction: each was held to it) and it still lies between the points
    /// where they pass and fail (else it is bisected again), which also spares 20 predicted
    /// cycles a cycle (measured: a learning cycle of paper.json at 5e-4 s cost 40 ms instead of
    /// 4 ms when the edge was bisected anew for every change of the gains).
    fn corners(&mut self) -> Vec<(f64, f64)> {
        let Some(env) = self.settings.envelope else {
            return vec![];
        };
        let (settings, applied, reset) = (self.settings, self.applied, self.reset);
        let passes = |c: (f64, f64)| env.check_corner(&settings, &applied, reset, c).is_ok();
        let all = Envelope::corners(&settings);
        let verdicts: Vec<bool> = all.iter().map(|&c| passes(c)).collect();
        let mut kept: Vec<(f64, f64)> = all
            .iter()
            .zip(&verdicts)
            .filter(|(_, &ok)| ok)
            .map(|(&c, _)| c)
            .collect();
        for (n, level) in [1.0, -1.0].into_iter().enumerate() {
            let mut series: Vec<((f64, f64), bool)> = all
                .iter()
                .zip(&verdicts)
                .filter(|((_, se), _)| *se == level)
                .map(|(&c, &ok)| (c, ok))
                .collect();
            series.sort_by(|a, b| b.0 .0.total_cmp(&a.0 .0));
            let Some(w) = series.windows(2).find(|w| w[0].1 && !w[1].1) else {
                // The gains in force pass every point of this level, or none: no edge between.
                self.edges[n] = None;
                continue;
            };
            // The kept edge must still lie between the points where the gains in force pass and
            // fail (they may have come to pass softer points) and they must pass there.
            if let Some(e) =
                self.edges[n].filter(|&e| w[1].0 .0 < e && e <= w[0].0 .0 && passes((e, level)))
            {
                kept.push((e, level));
                continue;
            }
            self.edges[n] = None;
            let (mut inside, mut outside) = (w[0].0 .0, w[1].0 .0);
            for _ in 0..ENVELOPE_BISECTIONS {
                let mid = 0.5 * (inside + outside);
                if passes((mid, level)) {
                    inside = mid;
                } else {
                    outside = mid;
                }
            }
            if inside != w[0].0 .0 {
                self.edges[n] = Some(inside);
                kept.push((inside, level));
            }
        }
        // Softest first: where a candidate fails, it mostly fails there, and a verdict stops at
        // the first failing plant (the projection's bisection makes a dozen verdicts a cycle).
        kept.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
        kept
    }

    /// Apply `candidate`, or what the safeguard makes of it (`Err`: why the candidate itself
    /// was refused). Mode Keep: the last applied gains stay. Mode Project: the admissible point
    /// closest to the candidate on the segments toward it from the learner's dither-free centre
    /// (the dither shrunk until it passes), from the last applied gains and from the nominal
    /// ones (bisection; every point applied passes every check). From the last
    /// gains alone the projection sticks at a boundary the candidates lie beyond (measured on
    /// paper.json: k pushed to 0.002 with every later candidate at k < 0, 26 cycles frozen);
    /// the nominal gains are always a way back. If neither passes now (the step changed),
    /// nothing moves and the refusal says why.
    fn install(&mut self, candidate: Gains) -> Result<(), Refusal> {
        self.install_as(candidate, self.settings.safeguard_mode)
    }

    fn install_as(&mut self, candidate: Gains, mode: SafeguardMode) -> Result<(), Refusal> {
        self.candidate = candidate;
        self.fraction = 1.0;
        let corners = if self.settings.safeguard {
            self.corners()
        } else {
            vec![]
        };
        let verdict = if self.settings.safeguard {
            self.verdict(&candidate, &corners)
        } else {
            Ok(())
        };
        self.rejected = verdict.is_err();
        let Err(why) = verdict else {
            self.apply(candidate);
            // It passed at every plant the gains before it kept inside: those still hold (the
            // others are recomputed for it only when the next candidate comes).
            return Ok(());
        };
        self.rejections += 1;
        self.fraction = 0.0;
        if mode == SafeguardMode::Keep {
            return Err(why);
        }
        // The dither shrunk toward the learner's centre, else the segment from the nominal
        // gains, else from the gains in force: the first anchor that passes. (Preferring the
        // point closest to the candidate picks the gains in force whenever they sit on the
        // boundary the candidates lie beyond, and the gains freeze: measured on paper.json.)
        let mut centre = self.law.centre(&self.settings.nominal);
        let mut candidate = candidate;
        if mode == SafeguardMode::ProjectCentre {
            // k ≤ 0 is the one constraint a coordinate bounds by itself: the centre's and the
            // candidate's k are first held at K_FLOOR of the nominal k (the integrator state of
            // k winds up below 0 as the others do; measured: 10 cycles at k ≈ 3e-6 otherwise).
            // (External gains have no centre: their k is theirs.)
            let floor = K_FLOOR * self.settings.nominal.k;
            let mut moved = None;
            if let Some(c) = centre.as_mut() {
                candidate.k = candidate.k.max(floor);
                if c.k < floor {
                    c.k = floor;
                    moved = Some(3..4);
                }
            }
            if let Some(c) = centre.filter(|c| self.verdict(c, &corners).is_err()) {
                if let Some(pulled) = self.pull_back(&c, &corners) {
                    // The candidate is the centre plus the dither: the same dither about the
                    // centre pulled back.
                    let (cand, (old, new)) =
                        (candidate.as_array(), (c.as_array(), pulled.as_array()));
                    candidate =
                        Gains::from_array(std::array::from_fn(|j| cand[j] - old[j] + new[j]));
                    centre = Some(pulled);
                    moved = Some(0..4);
                }
            }
            if let (Some(c), Some(which)) = (centre, moved) {
                self.law.set_centre(&self.settings.nominal, &c, which);
            }
            if self.verdict(&candidate, &corners).is_ok() {
                self.apply_toward(candidate);
                return Err(why);
            }
        }
        let anchors: Vec<Gains> = centre
            .into_iter()
            .chain([self.settings.nominal, self.applied])
            .collect();
        let mut best = None;
        let mut last_refusal = None;
        for anchor in anchors {
            match self.verdict(&anchor, &corners) {
                Err(r) => {
                    last_refusal.get_or_insert(r);
                }
                Ok(()) => {
                    // Mode 3: backed off the boundary, so that the next cycle's anchors have room.
                    best = Some(if mode == SafeguardMode::ProjectCentre {
                        self.project_inside(&anchor, &candidate, &corners)
                    } else {
                        self.project(&anchor, &candidate, &corners).1
                    });
                    break;
                }
            }
        }
        match best {
            None => Err(Refusal::NoAdmissiblePoint {
                last: Box::new(last_refusal.unwrap_or(why)),
            }),
            Some(g) => {
                self.apply_toward(g);
                Err(why)
            }
        }
    }

    /// The centre of a law pulled back inside the admissible set (safeguard mode 3): the
    /// furthest admissible point from the nominal gains (else from the gains in force) toward
    /// `centre`, backed off by `CENTRE_BACKOFF` of that distance so that a dither about it has
    /// room in every direction. None if neither anchor passes.
    fn pull_back(&self, centre: &Gains, corners: &[(f64, f64)]) -> Option<Gains> {
        [self.settings.nominal, self.applied]
            .into_iter()
            .find(|a| self.verdict(a, corners).is_ok())
            .map(|anchor| self.project_inside(&anchor, centre, corners))
    }

    /// [`Learner::project`]'s point backed off the boundary by `CENTRE_BACKOFF` of the
    /// anchor-to-boundary distance, if that point passes too (the admissible part of the segment
    /// need not be an interval), else the bisection's point: either passes every check.
    fn project_inside(&self, anchor: &Gains, target: &Gains, corners: &[(f64, f64)]) -> Gains {
        let (lambda, g) = self.project(anchor, target, corners);
        let backed = along(anchor, target, lambda * (1.0 - CENTRE_BACKOFF));
        if self.verdict(&backed, corners).is_ok() {
            backed
        } else {
            g
        }
    }

    /// Apply `g` in place of the refused candidate, recording how far toward the candidate it is.
    fn apply_toward(&mut self, g: Gains) {
        // How far toward the candidate, measured from the last applied gains.
        let (a, c, g_) = (
            self.applied.as_array(),
            self.candidate.as_array(),
            g.as_array(),
        );
        let (num, den) = (0..4).fold((0.0, 0.0), |(n, d), j| {
            (
                n + (g_[j] - a[j]) * (c[j] - a[j]),
                d + (c[j] - a[j]).powi(2),
            )
        });
        self.fraction = if den > 0.0 {
            (num / den).clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.apply(g);
    }

    /// The admissible point furthest toward `candidate` on the segment from `anchor` (which
    /// passes): λ and the gains at λ.
    fn project(&self, anchor: &Gains, candidate: &Gains, corners: &[(f64, f64)]) -> (f64, Gains) {
        let at = |l: f64| along(anchor, candidate, l);
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..PROJECTION_BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if self.verdict(&at(mid), corners).is_ok() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        (lo, if lo == 0.0 { *anchor } else { at(lo) })
    }

    fn apply(&mut self, gains: Gains) {
        if gains != self.applied {
            // P is recomputed only when the gains change. No unique P exists only for gains
            // with λi + λj = 0, which the safeguard excludes; without it the previous P stays.
            if let Some(p) = lyapunov_p(&gains) {
                self.p = p.as_slice().try_into().expect("3x3");
            }
            self.applied = gains;
            self.installed_at = self.limit.step;
        }
    }

    /// The plant's reset state (x, v) for the envelope check (default: the plant's start values).
    pub fn set_reset(&mut self, x: f64, v: f64) {
        self.reset = [x, v];
        self.edges = [None; 2];
    }

    /// How far toward the candidate this cycle's gains are (1 the candidate, 0 the last kept).
    pub fn fraction(&self) -> f64 {
        self.fraction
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
        if !((0.0..=1.0).contains(&self.fraction) && self.reset.iter().all(|x| x.is_finite())) {
            return Err(format!(
                "gains fraction {} and reset state {:?}",
                self.fraction, self.reset
            ));
        }
        // An edge outside the bracket of grid points where the gains in force pass and fail, or
        // where they fail, is recomputed at the next check (`corners`); one inside, where they
        // pass, is a point some run could have found, so the range is what is checked here.
        if self
            .edges
            .iter()
            .flatten()
            .any(|e| !(-1.0..=1.0).contains(e))
        {
            return Err(format!(
                "envelope edges {:?} outside [-1, 1] of the bounds",
                self.edges
            ));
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
        self.law
            .centre(&self.settings.nominal)
            .unwrap_or(self.applied)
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
