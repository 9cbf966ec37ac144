//! The safeguard: what the controller applies of a learner's candidate gains
//! (docs/design.md, "The safeguard", describes the policy and the measurements behind it).
//!
//! A candidate passes when its error dynamics are Hurwitz with k > 0 (Theorem 1,
//! [`crate::gains::Gains::admissibility`]), when the communication step resolves its fastest
//! error pole ([`sampled::SampledLimit`]) and, with the envelope on, when its cycle predicted
//! at the plants the gains in force keep inside stays inside too ([`envelope::Envelope`]) and
//! costs at most `cost_bound` times what the best finished cycle's gains cost there
//! ([`CostBound`]). A refused candidate is replaced according to the [`SafeguardMode`]
//! ([`projection`]). The one entry point is [`Safeguard::admit`].

pub mod envelope;
pub mod projection;
pub mod sampled;

use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::cost::Cost;
use crate::gains::Gains;
use crate::law::NominalModel;
use crate::reference::Reference;
use crate::refusal::Refusal;
use envelope::{Edges, Envelope, Plant};
use sampled::SampledLimit;

/// What the safeguard applies when it refuses a candidate (the `safeguard_mode` parameter).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafeguardMode {
    /// 1: the last applied gains stay (the gains and Q freeze until a candidate passes).
    Keep,
    /// 2: the point that passes furthest toward the candidate on the segment from the learner's
    /// dither-free centre (the dither shrunk until it passes), else from the nominal gains, else
    /// from the gains in force: the gains, and Q with them, keep moving with the dither.
    Project,
    /// 3: as `Project`, and first the learner's centre is pulled back inside the set of gains that pass
    /// when it has left it (anti-windup), so that the dither about it always has room; the
    /// projected points are backed off the boundary.
    ProjectCentre,
}

impl SafeguardMode {
    /// The value of the `safeguard_mode` parameter.
    pub fn from_code(code: i32) -> Option<SafeguardMode> {
        match code {
            1 => Some(SafeguardMode::Keep),
            2 => Some(SafeguardMode::Project),
            3 => Some(SafeguardMode::ProjectCentre),
            _ => None,
        }
    }
}

/// The safeguard's settings (None in the controller's settings: the safeguard is off and
/// every candidate is applied as it is).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafeguardSettings {
    pub mode: SafeguardMode,
    /// Largest h·ρ(Ã_r) of the sampled-data limit; 0: Routh–Hurwitz only.
    pub sampled_margin: f64,
    /// The physical envelope (None: off).
    pub envelope: Option<Envelope>,
    /// The bound on a predicted cycle's cost, as a multiple of the best finished cycle's
    /// (checked at the envelope's plants, so only with the envelope on); 0: off.
    pub cost_bound: f64,
}

/// What a verdict needs of the controller's settings.
#[derive(Clone, Copy, Debug)]
pub struct Context<'a> {
    pub settings: &'a SafeguardSettings,
    pub model: &'a NominalModel,
    pub reference: &'a Reference,
    pub nominal: &'a Gains,
    /// The learning cost: the envelope's predicted cycles are costed with it.
    pub cost: &'a Cost,
}

/// The gains of the cheapest finished cycle and its measured cost: min(Q(1), best Q so far).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Best {
    pub gains: Gains,
    pub q: f64,
}

/// The predicted costs of the best gains at the plants already asked for, from the reset state
/// in force (recomputed when either changes). Not part of the FMU state: the predictions are
/// deterministic, so a restored instance recomputes them bit for bit; equal whatever it holds.
#[derive(Clone, Debug, Default)]
struct BestCosts(Vec<(Level, Plant, Option<f64>)>);

/// Which finished cycle's gains a cost bound is relative to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// The cheapest finished cycle, min(Q(1), best Q so far): the bound in force.
    Best,
    /// Cycle 1 (Q(1)): the bound that holds when no point toward the candidate passes the
    /// first (the projection would keep the gains in force, see [`Safeguard::admit`]).
    First,
}

impl PartialEq for BestCosts {
    fn eq(&self, _: &BestCosts) -> bool {
        true
    }
}

/// A predicted cycle's key: the gains, the plant and the reset state (x, v), bit for bit.
type PredictionKey = ([u64; 4], [u64; 2], [u64; 2]);

/// The predicted cycles already made, for the verdicts of this cycle end and the one before:
/// a prediction is deterministic (the same gains, plant, reset state and settings give the same
/// cycle bit for bit), and about a fifth of a run's predictions repeat one of the two cycle
/// ends' (the nominal gains and the gains in force are predicted at the same plants again and
/// again; docs/design.md, "What the safeguard costs", has the counts). `context` is the settings the
/// predictions were made with (written out in full; another context empties the memo). Not part
/// of the FMU state, equal whatever it holds, like [`BestCosts`], and written without its
/// contents (a restored instance, which starts with none, prints as the original does).
#[derive(Clone, Default)]
struct Predictions {
    context: String,
    now: HashMap<PredictionKey, Result<f64, Refusal>>,
    before: HashMap<PredictionKey, Result<f64, Refusal>>,
    /// How many predicted cycles were made (not found kept).
    made: u64,
}

impl PartialEq for Predictions {
    fn eq(&self, _: &Predictions) -> bool {
        true
    }
}

impl std::fmt::Debug for Predictions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Predictions").finish_non_exhaustive()
    }
}

impl Predictions {
    /// Predictions in `context` from now on: those kept for another are dropped.
    fn use_context(&mut self, context: String) {
        if context != self.context {
            *self = Predictions {
                context,
                made: self.made,
                ..Predictions::default()
            };
        }
    }

    /// A new cycle end: the last one's predictions become the ones before, older ones are
    /// dropped.
    fn next_cycle_end(&mut self) {
        self.before = std::mem::take(&mut self.now);
    }

    /// The prediction under `key`, made by `predict` if neither cycle end has it.
    fn get(
        &mut self,
        key: PredictionKey,
        predict: impl FnOnce() -> Result<f64, Refusal>,
    ) -> Result<f64, Refusal> {
        if let Some(r) = self.now.get(&key) {
            return r.clone();
        }
        let r = match self.before.get(&key) {
            Some(r) => r.clone(),
            None => {
                self.made += 1;
                predict()
            }
        };
        self.now.insert(key, r.clone());
        r
    }
}

/// The cost bound at one plant: the reference gains' predicted Q there and the bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CostBound {
    pub level: Level,
    pub reference_predicted: f64,
    pub reference_measured: f64,
    pub bound: f64,
}

/// The running state of the safeguard (part of the FMU state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Safeguard {
    /// The sampled-data limit, with the step of the last finished cycle.
    limit: SampledLimit,
    /// The step the sampled-data limit had when the gains in force were installed (None:
    /// installed at initialization, before any step).
    installed_at: Option<f64>,
    /// The plant's reset state (x, v) the envelope predicts cycles from.
    reset: [f64; 2],
    /// The envelope's softest plants between grid points (see [`Envelope::held_plants`]).
    edges: Edges,
    /// The cheapest finished cycle's gains and cost (None before the first cycle ends).
    best: Option<Best>,
    /// Cycle 1's gains and cost Q(1).
    first: Option<Best>,
    #[serde(skip)]
    best_costs: BestCosts,
    #[serde(skip)]
    predictions: RefCell<Predictions>,
}

/// The anti-windup's move of a learner's centre: to `gains` in the components `which`.
#[derive(Clone, Debug, PartialEq)]
pub struct CentreMove {
    pub gains: Gains,
    pub which: Range<usize>,
}

/// The safeguard's decision on a candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct Admission {
    /// The gains to apply (None: the gains in force stay).
    pub applied: Option<Gains>,
    /// How far toward the candidate the applied gains are, measured from the gains in force
    /// (1: the candidate itself; 0: the gains in force kept).
    pub fraction: f64,
    /// Why the candidate itself was not applied, if it was not.
    pub refused: Option<Refusal>,
    /// The learner's centre moved inside the set of gains that pass (mode 3), if it was.
    pub centre: Option<CentreMove>,
}

impl Admission {
    /// The candidate applied as it is (it passed, or the safeguard is off).
    pub fn accepted(candidate: Gains) -> Admission {
        Admission {
            applied: Some(candidate),
            fraction: 1.0,
            refused: None,
            centre: None,
        }
    }
}

/// A verdict's frame: the settings, the gains in force and the envelope's plants held to.
struct Plants<'a> {
    ctx: &'a Context<'a>,
    held: Vec<Plant>,
    /// The cost bound at each held plant (None: none there).
    bounds: Vec<Option<CostBound>>,
    /// The plant the last failing verdict failed at, checked first by the next: a projection's
    /// failing points mostly fail where the one before failed, and a verdict stops at the first
    /// plant that fails (whether gains pass does not depend on the order).
    last_failed: Cell<usize>,
}

/// The cost bound's reference at a plant is the best gains' predicted Q there, but no less than
/// this fraction of their measured Q: the terminal cost of a predicted cycle can pass near 0
/// by chance at one plant (z(t_f) crossing 0), where any other gains would then fail.
pub const COST_FLOOR: f64 = 0.01;

/// Mode 3: the smallest k of a centre or a candidate, as a fraction of the nominal k.
const K_FLOOR: f64 = 0.1;

impl Safeguard {
    /// The safeguard for a run: the sampled-data limit's bound d2 along the reference
    /// (`margin`: its largest h·ρ), the reset state the plant's start values.
    pub fn new(
        model: &NominalModel,
        reference: &Reference,
        margin: f64,
    ) -> Result<Safeguard, String> {
        let limit = SampledLimit {
            margin,
            bound: model.largest_bound(reference),
            step: None,
        };
        if !limit.bound.is_finite() {
            return Err(format!(
                "the uncertainty bound along the reference, (delta_stiffness_max |v_ref| + delta_damping_max |a_ref|)/m, is {}: check delta_*_max, stroke and cycle_time",
                limit.bound
            ));
        }
        Ok(Safeguard {
            limit,
            installed_at: None,
            reset: [fmu_plant::START.x, fmu_plant::START.v],
            edges: [None; 2],
            best: None,
            first: None,
            best_costs: BestCosts::default(),
            predictions: RefCell::default(),
        })
    }

    /// A cycle that ran with `gains` cost `q` (measured): the best cycle so far if it is the
    /// first or cheaper than the best (the reference of the cost bound).
    pub fn observe_cost(&mut self, gains: &Gains, q: f64) {
        self.first.get_or_insert(Best { gains: *gains, q });
        if self.best.is_none_or(|b| q < b.q) {
            self.best = Some(Best { gains: *gains, q });
            self.best_costs
                .0
                .retain(|(level, _, _)| *level == Level::First);
        }
    }

    /// The cheapest finished cycle's gains and cost (None before the first cycle ends).
    pub fn best(&self) -> Option<&Best> {
        self.best.as_ref()
    }

    /// Cycle 1's gains and cost (None before it ends).
    pub fn first(&self) -> Option<&Best> {
        self.first.as_ref()
    }

    /// The cost bound at `plant`: `cost_bound` times the best gains' Q predicted there (at
    /// least [`COST_FLOOR`] of their measured Q). None when it is off, before the first cycle
    /// ends, and at a plant where the best gains' predicted cycle leaves the envelope (no cost
    /// to compare with; the envelope itself still holds there).
    fn cost_bound_at(&mut self, ctx: &Context, plant: Plant, level: Level) -> Option<CostBound> {
        let s = ctx.settings;
        let reference = match level {
            Level::Best => self.best,
            Level::First => self.first,
        };
        let (env, best) = (s.envelope.as_ref()?, reference?);
        if s.cost_bound == 0.0 {
            return None;
        }
        let bits = |p: Plant| (p.0.to_bits(), p.1.to_bits());
        let cached = self
            .best_costs
            .0
            .iter()
            .find(|(l, p, _)| *l == level && bits(*p) == bits(plant))
            .map(|(_, _, q)| *q);
        let predicted = match cached {
            Some(q) => q,
            None => {
                let q = self.predict(ctx, env, &best.gains, plant).ok();
                self.best_costs.0.push((level, plant, q));
                q
            }
        }?;
        Some(CostBound {
            level,
            reference_predicted: predicted,
            reference_measured: best.q,
            bound: s.cost_bound * predicted.max(COST_FLOOR * best.q),
        })
    }

    /// The sampled-data limit in force.
    pub fn limit(&self) -> &SampledLimit {
        &self.limit
    }

    /// The communication step the next verdicts are made for (None: continuous time).
    pub fn set_step(&mut self, step: Option<f64>) {
        self.limit.step = step;
    }

    /// The communication step, seen at the first doStep: from then on the sampled-data limit
    /// is known. `Err` says why the gains in force (applied at initialization) fail it.
    pub fn observe_step(&mut self, h: f64, in_force: &Gains) -> Result<(), Refusal> {
        if self.limit.step.is_some() {
            return Ok(());
        }
        self.limit.step = Some(h);
        self.limit.check(in_force)
    }

    /// New gains were put in force: they passed at the step the limit has now.
    pub fn installed(&mut self) {
        self.installed_at = self.limit.step;
    }

    /// The plant's reset state (x, v) the envelope predicts from (default: the plant's start
    /// values). The envelope's edges are found anew for it.
    pub fn set_reset(&mut self, x: f64, v: f64) {
        self.reset = [x, v];
        self.edges = [None; 2];
        self.best_costs = BestCosts::default();
    }

    /// The verdict on `gains`: Theorem 1 and the sampled-data limit, then the envelope and
    /// the cost bound at the held plants (one predicted cycle per plant gives both).
    fn verdict(&self, p: &Plants, gains: &Gains) -> Result<(), Refusal> {
        self.limit.applicability(gains)?;
        if let Some(env) = &p.ctx.settings.envelope {
            let m = p.ctx.model;
            let first = p.last_failed.get().min(p.held.len().saturating_sub(1));
            let order = std::iter::once(first).chain((0..p.held.len()).filter(|&j| j != first));
            for j in order.take(p.held.len()) {
                let (plant, bound) = (p.held[j], &p.bounds[j]);
                let q = self
                    .predict(p.ctx, env, gains, plant)
                    .inspect_err(|_| p.last_failed.set(j))?;
                if let Some(b) = bound.filter(|b| !(q <= b.bound)) {
                    p.last_failed.set(j);
                    return Err(Refusal::CycleCost {
                        delta_stiffness: plant.0 * m.delta_stiffness_max,
                        delta_damping: plant.1 * m.delta_damping_max,
                        predicted: q,
                        first_cycle: b.level == Level::First,
                        reference_predicted: b.reference_predicted,
                        reference_measured: b.reference_measured,
                        cost_bound: p.ctx.settings.cost_bound,
                    });
                }
            }
        }
        Ok(())
    }

    /// The predictions kept are for `ctx`'s settings: what they depend on besides the gains,
    /// the plant and the reset state, written out in full.
    fn use_context(&mut self, ctx: &Context) {
        let context = format!(
            "{:?} {:?} {:?} {:?}",
            ctx.model, ctx.reference, ctx.cost, ctx.settings.envelope
        );
        self.predictions.get_mut().use_context(context);
    }

    /// The envelope's prediction of `gains`' cycle at `plant` from the reset state in force
    /// ([`Envelope::predict`] with the learning cost), made once and kept for this cycle end's
    /// verdicts and the next's ([`Predictions`]).
    fn predict(
        &self,
        ctx: &Context,
        env: &Envelope,
        gains: &Gains,
        plant: Plant,
    ) -> Result<f64, Refusal> {
        let key = (
            gains.as_array().map(f64::to_bits),
            [plant.0.to_bits(), plant.1.to_bits()],
            self.reset.map(f64::to_bits),
        );
        self.predictions.borrow_mut().get(key, || {
            env.predict(ctx.model, ctx.reference, ctx.cost, gains, self.reset, plant)
        })
    }

    /// The cost bounds at `plants` (see [`Safeguard::cost_bound_at`]).
    pub fn cost_bounds(
        &mut self,
        ctx: &Context,
        plants: &[Plant],
        level: Level,
    ) -> Vec<Option<CostBound>> {
        self.use_context(ctx);
        plants
            .iter()
            .map(|&c| self.cost_bound_at(ctx, c, level))
            .collect()
    }

    /// The plants a candidate is held to with the gains `in_force` (the envelope's, none
    /// without it).
    pub fn held_plants(&mut self, ctx: &Context, in_force: &Gains) -> Vec<Plant> {
        let Some(env) = &ctx.settings.envelope else {
            return vec![];
        };
        self.use_context(ctx);
        let mut edges = self.edges;
        let costed = Envelope::held_plants_with(ctx.model, &mut edges, |c| {
            self.predict(ctx, env, in_force, c)
        });
        self.edges = edges;
        // The gains in force's predicted costs there are the reference's when they are the best
        // or cycle 1's gains: kept for the cost bound (the same predictions, bit for bit).
        let bits = |p: &Plant| (p.0.to_bits(), p.1.to_bits());
        for (level, reference) in [(Level::Best, self.best), (Level::First, self.first)] {
            if reference.is_some_and(|r| r.gains == *in_force) {
                for &(plant, q) in &costed {
                    let known = self
                        .best_costs
                        .0
                        .iter()
                        .any(|(l, p, _)| *l == level && bits(p) == bits(&plant));
                    if !known && !q.is_nan() {
                        self.best_costs.0.push((level, plant, Some(q)));
                    }
                }
            }
        }
        costed.into_iter().map(|(c, _)| c).collect()
    }

    /// The reset state the envelope predicts from.
    pub fn reset(&self) -> [f64; 2] {
        self.reset
    }

    /// The safeguard's decision on `candidate`, with the gains `in_force` and the learner's
    /// dither-free `centre` (None for external gains), in `mode` (the settings' mode except at
    /// the first cycle, which keeps the nominal gains on a refusal: cycle 1 then measures the
    /// nominal loop, whose Q(1) the paper's amplitude schedule scales by).
    ///
    /// Mode Keep: the gains in force stay. Mode Project: the point that passes closest to the
    /// candidate on the segment toward it from the learner's centre (the dither shrunk until
    /// it passes), else from the nominal gains, else from the gains in force (bisection;
    /// every point applied passes every check). From the gains in force alone the projection
    /// sticks at a boundary the candidates lie beyond (measured on paper.json: k pushed to
    /// 0.002 with every later candidate at k < 0, 26 cycles frozen); the nominal gains are
    /// always a way back. Preferring the point closest to the candidate picks the gains in
    /// force whenever they sit on that boundary, and the gains freeze. Mode ProjectCentre: as
    /// Project, the centre first pulled back inside (anti-windup), the points backed off the
    /// boundary. If no anchor passes (the step changed), nothing moves and the refusal says
    /// why.
    pub fn admit(
        &mut self,
        ctx: &Context,
        mode: SafeguardMode,
        candidate: Gains,
        centre: Option<Gains>,
        in_force: &Gains,
    ) -> Admission {
        self.use_context(ctx);
        self.predictions.get_mut().next_cycle_end();
        let held = self.held_plants(ctx, in_force);
        let bounds = self.cost_bounds(ctx, &held, Level::Best);
        let stuck = |a: &Admission| a.refused.is_some() && a.applied.is_none_or(|g| g == *in_force);
        let with_best = self.decide(ctx, mode, candidate, centre, in_force, &held, bounds);
        // The bound relative to the best cycle leaves no point toward the candidate but the gains
        // in force (measured: the paper's law sat 6 cycles on gains at the Routh–Hurwitz
        // boundary, the nominal gains, its way out, costing more than twice the best cycle):
        // the bound relative to cycle 1 decides instead, which cycle 1's gains (the nominal ones, most often) pass
        // whenever they ran cycle 1.
        let first_differs = self.first.map(|f| f.gains) != self.best.map(|b| b.gains);
        if mode != SafeguardMode::Keep && stuck(&with_best) && first_differs {
            let bounds = self.cost_bounds(ctx, &held, Level::First);
            let with_first = self.decide(ctx, mode, candidate, centre, in_force, &held, bounds);
            if !stuck(&with_first) {
                return with_first;
            }
        }
        with_best
    }

    /// [`Safeguard::admit`] with the plants `held` and the cost `bounds` at them.
    #[allow(clippy::too_many_arguments)]
    fn decide(
        &self,
        ctx: &Context,
        mode: SafeguardMode,
        candidate: Gains,
        centre: Option<Gains>,
        in_force: &Gains,
        held: &[Plant],
        bounds: Vec<Option<CostBound>>,
    ) -> Admission {
        let p = Plants {
            ctx,
            held: held.to_vec(),
            bounds,
            last_failed: Cell::new(0),
        };
        let passes = |g: &Gains| self.verdict(&p, g).is_ok();
        let Err(why) = self.verdict(&p, &candidate) else {
            // It passed at every plant the gains before it kept inside: those still hold (the
            // others are recomputed for it only when the next candidate comes).
            return Admission::accepted(candidate);
        };
        let refused = |applied: Option<Gains>, centre, why| Admission {
            fraction: applied.map_or(0.0, |g| fraction(in_force, &candidate, &g)),
            applied,
            refused: Some(why),
            centre,
        };
        if mode == SafeguardMode::Keep {
            return refused(None, None, why);
        }
        // The reference cycle's gains pass their cost bound by construction (cost_bound >= 1):
        // the last anchors, so that the cost bound alone never leaves the projection without one.
        let anchors: Vec<Gains> = [*ctx.nominal, *in_force]
            .into_iter()
            .chain(self.best.map(|b| b.gains))
            .chain(self.first.map(|b| b.gains))
            .collect();
        let mut centre = centre;
        let mut target = candidate;
        let mut centre_move = None;
        if mode == SafeguardMode::ProjectCentre {
            // k ≤ 0 is the one constraint a coordinate bounds by itself: the centre's and the
            // candidate's k are first held at K_FLOOR of the nominal k (the integrator state of
            // k winds up below 0 as the others do; measured: 10 cycles at k ≈ 3e-6 otherwise).
            // (External gains have no centre: their k is theirs.)
            let floor = K_FLOOR * ctx.nominal.k;
            let mut moved = None;
            if let Some(c) = centre.as_mut() {
                target.k = target.k.max(floor);
                if c.k < floor {
                    c.k = floor;
                    moved = Some(3..4);
                }
            }
            if let Some(c) = centre.filter(|c| !passes(c)) {
                if let Some(pulled) = projection::pull_back(&passes, &anchors, &c) {
                    // The candidate is the centre plus the dither: the same dither about the
                    // centre pulled back.
                    let (cand, (old, new)) = (target.as_array(), (c.as_array(), pulled.as_array()));
                    target = Gains::from_array(std::array::from_fn(|j| cand[j] - old[j] + new[j]));
                    centre = Some(pulled);
                    moved = Some(0..4);
                }
            }
            centre_move = centre
                .zip(moved)
                .map(|(gains, which)| CentreMove { gains, which });
            if passes(&target) {
                return refused(Some(target), centre_move, why);
            }
        }
        let mut last_refusal = None;
        for anchor in centre.into_iter().chain(anchors.iter().copied()) {
            match self.verdict(&p, &anchor) {
                Err(r) => {
                    last_refusal.get_or_insert(r);
                }
                Ok(()) => {
                    // Mode 3: backed off the boundary, so that the next cycle's anchors have room.
                    let g = if mode == SafeguardMode::ProjectCentre {
                        projection::project_inside(&passes, &anchor, &target)
                    } else {
                        projection::project(&passes, &anchor, &target).1
                    };
                    return refused(Some(g), centre_move, why);
                }
            }
        }
        refused(
            None,
            centre_move,
            Refusal::NoPassingAnchor {
                last: Box::new(last_refusal.unwrap_or(why)),
            },
        )
    }

    /// A restored safeguard against the one the settings make (`fresh`): the same limit, its
    /// steps positive, its reset state finite, its edges within the bounds.
    pub fn check_restored(&self, fresh: &Safeguard) -> Result<(), String> {
        let (l, f) = (&self.limit, &fresh.limit);
        if l.margin.to_bits() != f.margin.to_bits() || l.bound.to_bits() != f.bound.to_bits() {
            return Err(format!(
                "the sampled-data limit {l:?} is not the settings' {f:?}"
            ));
        }
        for (name, h) in [("limit.step", l.step), ("installed_at", self.installed_at)] {
            if h.is_some_and(|h| !(h > 0.0 && h.is_finite())) {
                return Err(format!("{name} = {h:?}"));
            }
        }
        if !self.reset.iter().all(|x| x.is_finite()) {
            return Err(format!("the envelope's reset state {:?}", self.reset));
        }
        for b in self.best.iter().chain(&self.first) {
            if !(b.q.is_finite() && b.q >= 0.0 && b.gains.as_array().iter().all(|g| g.is_finite()))
            {
                return Err(format!("the best cycle {b:?}"));
            }
        }
        // An edge outside the bracket of grid points where the gains in force pass and fail, or
        // where they fail, is recomputed at the next check (`held_plants`); one inside, where
        // they pass, is a point some run could have found, so the range is what is checked.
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
        Ok(())
    }

    /// Restored gains in force: they passed Theorem 1 and the sampled-data limit at the step
    /// they were installed at (non-admissible gains are never applied).
    pub fn check_in_force(&self, gains: &Gains) -> Result<(), String> {
        let limit = SampledLimit {
            step: self.installed_at,
            ..self.limit
        };
        gains
            .admissibility()
            .and_then(|()| limit.check(gains))
            .map_err(|why| format!("applied gains {gains:?}: {why}"))
    }
}

/// How far toward `candidate` the gains `g` are, measured from `from` (the projection of
/// g − from on candidate − from, in [0, 1]).
fn fraction(from: &Gains, candidate: &Gains, g: &Gains) -> f64 {
    let (a, c, g) = (from.as_array(), candidate.as_array(), g.as_array());
    let (num, den) = (0..4).fold((0.0, 0.0), |(n, d), j| {
        (n + (g[j] - a[j]) * (c[j] - a[j]), d + (c[j] - a[j]).powi(2))
    });
    if den > 0.0 {
        (num / den).clamp(0.0, 1.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmu_plant::physics::Params;

    const NOMINAL: Gains = Gains::PAPER_NOMINAL;
    /// Not Hurwitz: K3 > 0.
    const UNSTABLE: Gains = Gains {
        k3: 26.0,
        ..Gains::PAPER_NOMINAL
    };

    fn model(delta_stiffness_max: f64) -> NominalModel {
        NominalModel {
            plant: Params::PAPER,
            delta_stiffness_max,
            delta_damping_max: 0.1506,
        }
    }

    const REFERENCE: Reference = Reference {
        stroke: 5e-4,
        cycle_time: 1.0,
    };

    /// The integral cost with the default weights, in mm units.
    const COST: Cost = Cost {
        kind: crate::cost::CostKind::Integral,
        weights: [500.0, 500.0, 10.0],
        control_weight: 0.0,
        scale: 1000.0,
    };

    fn settings(mode: SafeguardMode, envelope: Option<Envelope>) -> SafeguardSettings {
        SafeguardSettings {
            mode,
            sampled_margin: 0.5,
            envelope,
            cost_bound: 2.0,
        }
    }

    /// The verdicts' frame with the paper's reference, its nominal gains and [`COST`].
    fn context<'a>(s: &'a SafeguardSettings, m: &'a NominalModel) -> Context<'a> {
        Context {
            settings: s,
            model: m,
            reference: &REFERENCE,
            nominal: &NOMINAL,
            cost: &COST,
        }
    }

    fn admit(
        s: &SafeguardSettings,
        m: &NominalModel,
        candidate: Gains,
        centre: Option<Gains>,
    ) -> (Safeguard, Admission) {
        let ctx = context(s, m);
        let mut sg = Safeguard::new(m, &REFERENCE, s.sampled_margin).unwrap();
        sg.set_step(Some(5e-4));
        let a = sg.admit(&ctx, s.mode, candidate, centre, &NOMINAL);
        (sg, a)
    }

    #[test]
    fn an_admissible_candidate_is_applied_as_it_is() {
        let fine = Gains {
            k1: -600.0,
            ..NOMINAL
        };
        for mode in [
            SafeguardMode::Keep,
            SafeguardMode::Project,
            SafeguardMode::ProjectCentre,
        ] {
            let (_, a) = admit(&settings(mode, None), &model(0.0), fine, None);
            assert_eq!(a, Admission::accepted(fine), "{mode:?}");
        }
    }

    #[test]
    fn each_mode_replaces_a_refused_candidate_as_documented() {
        let m = model(0.0);
        // Keep: nothing applied, fraction 0, the reason given.
        let (_, keep) = admit(&settings(SafeguardMode::Keep, None), &m, UNSTABLE, None);
        assert_eq!((keep.applied, keep.fraction), (None, 0.0));
        assert!(matches!(keep.refused, Some(Refusal::NotHurwitz { .. })));
        // Project: the furthest point of the segment that passes from the gains in force
        // (Routh–Hurwitz needs K3 < −4 here), passing every check.
        let (sg, project) = admit(&settings(SafeguardMode::Project, None), &m, UNSTABLE, None);
        let g = project.applied.expect("a point of the segment");
        assert!(g.k3 < -4.0 && g.k3 > -4.01, "{g:?}");
        assert!(sg.limit().applicability(&g).is_ok());
        assert!(
            (project.fraction - 22.0 / 52.0).abs() < 1e-3,
            "{}",
            project.fraction
        );
        assert!(matches!(project.refused, Some(Refusal::NotHurwitz { .. })));
        // ProjectCentre: backed off the boundary by a tenth of the anchor-to-boundary distance.
        let (_, inside) = admit(
            &settings(SafeguardMode::ProjectCentre, None),
            &m,
            UNSTABLE,
            None,
        );
        let h = inside.applied.expect("a point of the segment");
        assert!(h.k3 < g.k3 - 1.0 && h.k3 > -26.0, "{h:?} against {g:?}");
        assert_eq!(inside.centre, None, "external gains have no centre to move");
    }

    #[test]
    fn mode_3_pulls_a_wound_up_centre_back_inside_and_floors_k() {
        let m = model(0.0);
        let s = settings(SafeguardMode::ProjectCentre, None);
        // A centre that is not Hurwitz, the candidate a dither about it.
        let centre = Gains {
            k3: 10.0,
            ..NOMINAL
        };
        let candidate = Gains {
            k1: -520.0,
            k3: 12.0,
            ..NOMINAL
        };
        let (sg, a) = admit(&s, &m, candidate, Some(centre));
        let moved = a.centre.expect("the centre moved");
        assert_eq!(moved.which, 0..4);
        assert!(
            sg.limit().applicability(&moved.gains).is_ok(),
            "{:?}",
            moved.gains
        );
        assert!(moved.gains.k3 < -4.0, "{:?}", moved.gains);
        assert!(sg.limit().applicability(&a.applied.unwrap()).is_ok());
        // A centre whose k wound up below the floor: only k moves, to a tenth of the nominal k.
        let low_k = Gains { k: -3.0, ..NOMINAL };
        let (_, a) = admit(&s, &m, Gains { k: -2.5, ..NOMINAL }, Some(low_k));
        let moved = a.centre.expect("k floored");
        assert_eq!((moved.which, moved.gains.k), (3..4, 0.1));
        assert_eq!(a.applied.unwrap().k, 0.1, "the candidate's k floored too");
    }

    #[test]
    fn with_no_anchor_passing_nothing_moves_and_the_refusal_says_why() {
        let m = model(0.0);
        let s = SafeguardSettings {
            sampled_margin: 1e-9,
            ..settings(SafeguardMode::Project, None)
        };
        let (_, a) = admit(&s, &m, UNSTABLE, None);
        assert_eq!((a.applied, a.fraction), (None, 0.0));
        let why = a.refused.unwrap();
        assert!(matches!(why, Refusal::NoPassingAnchor { .. }), "{why}");
        assert!(why.to_string().contains("they stay"), "{why}");
    }

    #[test]
    fn the_envelope_finds_the_edge_between_grid_points_and_keeps_it() {
        // paper.json's bounds: the nominal gains close the gap at the softest plants.
        let m = model(316.0);
        let s = settings(
            SafeguardMode::ProjectCentre,
            Some(Envelope {
                gap_margin: 1e-6,
                current_max: 20.0,
            }),
        );
        let env = s.envelope.unwrap();
        let reset = [fmu_plant::START.x, fmu_plant::START.v];
        let mut edges = [None; 2];
        let plants = env.held_plants(&m, &REFERENCE, &NOMINAL, reset, &mut edges);
        let edge = edges[0].expect("an edge at the upper damping level");
        assert!(plants.contains(&(edge, 1.0)));
        assert!(env
            .check(&m, &REFERENCE, &NOMINAL, reset, (edge, 1.0))
            .is_ok());
        // Softer by 2^-20 of the grid spacing fails: the edge is where the gains stop passing.
        assert!(env
            .check(
                &m,
                &REFERENCE,
                &NOMINAL,
                reset,
                (edge - 0.25 * 2f64.powi(-19), 1.0)
            )
            .is_err());
        // Softest first, and the edge kept bit for bit on the next call.
        assert!(plants.windows(2).all(|w| w[0].0 <= w[1].0));
        let again = env.held_plants(&m, &REFERENCE, &NOMINAL, reset, &mut edges);
        assert_eq!((again, edges[0]), (plants, Some(edge)));
    }

    #[test]
    fn every_refusal_names_its_cause() {
        let limit = |margin| SampledLimit {
            margin,
            bound: 1.1,
            step: Some(1e-4),
        };
        let cases = [
            (
                limit(0.5).applicability(&Gains {
                    k1: f64::NAN,
                    ..NOMINAL
                }),
                "not finite",
            ),
            (limit(0.5).applicability(&UNSTABLE), "not Hurwitz"),
            (
                limit(0.5).applicability(&Gains { k: 0.0, ..NOMINAL }),
                "not positive",
            ),
            (
                limit(0.5).applicability(&Gains {
                    k: 1e308,
                    ..NOMINAL
                }),
                "spectral radius",
            ),
            (limit(1e-9).applicability(&NOMINAL), "sampled_margin"),
        ];
        for (r, words) in cases {
            let why = r.unwrap_err().to_string();
            assert!(why.contains(words), "{why} (wanted '{words}')");
        }
        let env = Refusal::Envelope {
            delta_stiffness: -316.0,
            delta_damping: 0.15,
            extremes: Some(crate::refusal::Extremes {
                min_gap: 1e-7,
                max_current: 9.0,
            }),
            gap_margin: 1e-6,
            current_max: 20.0,
        };
        assert!(env.to_string().contains("smallest gap 1e-7 m"), "{env}");
    }

    /// The scenario of the lightly damped gains: bounds 158 N/m, 0.0753 kg/s, the integral cost.
    fn lightly_damped() -> (NominalModel, SafeguardSettings) {
        let m = NominalModel {
            plant: Params::PAPER,
            delta_stiffness_max: 158.0,
            delta_damping_max: 0.0753,
        };
        let s = settings(
            SafeguardMode::ProjectCentre,
            Some(Envelope {
                gap_margin: 1e-5,
                current_max: 20.0,
            }),
        );
        (m, s)
    }

    /// Uniform numbers in [0, 1) from SplitMix64 seeded with `state`.
    fn splitmix(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn no_admitted_candidate_is_predicted_to_cost_more_than_the_bound() {
        let (m, s) = lightly_damped();
        let ctx = context(&s, &m);
        let env = s.envelope.unwrap();
        let mut sg = Safeguard::new(&m, &REFERENCE, s.sampled_margin).unwrap();
        sg.set_step(Some(1e-4));
        // Cycle 1 ran the nominal gains at a plant inside the bounds: its measured Q is the
        // one the nominal model predicts at delta_stiffness = +73 N/m (a plant of no grid).
        let reset = sg.reset();
        let q1 = env
            .predict(
                &m,
                &REFERENCE,
                &COST,
                &NOMINAL,
                reset,
                (73.0 / 158.0, -0.031 / 0.0753),
            )
            .unwrap();
        sg.observe_cost(&NOMINAL, q1);
        // Candidates log-uniform within a factor e^±2.5 of the nominal gains.
        let mut uniform = splitmix(0x2545_f491_4f6c_dd1d);
        let (mut refused, mut checked, mut in_force) = (0, 0, NOMINAL);
        // The lightly damped gains learners 1 and 2 reached in this scenario first.
        let lightly_damped = [
            [-878.0, -1045.0, -2.2, 1.6],
            [-201_714.0, -118_798.0, -3.5, 0.2],
        ];
        for i in 0..26 {
            let n = NOMINAL.as_array();
            let candidate = match lightly_damped.get(i) {
                Some(g) => Gains::from_array(*g),
                None => Gains::from_array(std::array::from_fn(|j| {
                    n[j] * (5.0 * uniform() - 2.5).exp()
                })),
            };
            let held = sg.held_plants(&ctx, &in_force);
            let bounds = sg.cost_bounds(&ctx, &held, Level::Best);
            let a = sg.admit(
                &ctx,
                SafeguardMode::ProjectCentre,
                candidate,
                None,
                &in_force,
            );
            let by_cost = matches!(a.refused, Some(Refusal::CycleCost { .. }));
            assert!(by_cost || i >= 2, "{:?}", a.refused);
            refused += by_cost as u32;
            let Some(g) = a.applied else { continue };
            for (&plant, bound) in held.iter().zip(&bounds) {
                // No bound where the best gains' own predicted cycle leaves the envelope.
                let Some(b) = bound else { continue };
                checked += 1;
                let q = env
                    .predict(&m, &REFERENCE, &COST, &g, reset, plant)
                    .unwrap();
                assert!(
                    q <= b.bound,
                    "{g:?} at {plant:?}: Q = {q} above {}",
                    b.bound
                );
                assert!(b.bound >= 2.0 * COST_FLOOR * q1);
            }
            in_force = g;
        }
        assert!(
            refused >= 3,
            "the bound refused {refused} of 26: the test would not fail"
        );
        assert!(checked >= 26, "{checked} bounds checked");
        // The best gains themselves always pass the cost bound: they are the last anchor.
        let best = sg.best().unwrap().gains;
        let again = sg.admit(&ctx, SafeguardMode::ProjectCentre, best, None, &in_force);
        assert!(
            !matches!(again.refused, Some(Refusal::CycleCost { .. })),
            "{again:?}"
        );
    }

    #[test]
    fn a_kept_prediction_is_the_prediction_made_again() {
        // The same cycle ends twice: one safeguard keeps its predictions from one cycle end to
        // the next, the other forgets them before each. Every admission and every state is the
        // same; the first makes fewer predicted cycles.
        let (m, s) = lightly_damped();
        let ctx = context(&s, &m);
        let mut warm = Safeguard::new(&m, &REFERENCE, s.sampled_margin).unwrap();
        warm.set_step(Some(1e-4));
        let mut cold = warm.clone();
        let (mut in_force, mut cold_made, mut refused) = (NOMINAL, 0, 0);
        let n = NOMINAL.as_array();
        // Candidates log-uniform within a factor e^±2.5 of the nominal gains, their centre
        // halfway there.
        let mut uniform = splitmix(0x9e37_79b9_7f4a_7c15);
        for i in 0..12 {
            let f: [f64; 4] = std::array::from_fn(|_| 5.0 * uniform() - 2.5);
            let candidate = Gains::from_array(std::array::from_fn(|j| n[j] * f[j].exp()));
            let centre = Gains::from_array(std::array::from_fn(|j| n[j] * (0.5 * f[j]).exp()));
            cold_made += cold.predictions.get_mut().made;
            cold.predictions = RefCell::default();
            let mode = SafeguardMode::ProjectCentre;
            let a = warm.admit(&ctx, mode, candidate, Some(centre), &in_force);
            let b = cold.admit(&ctx, mode, candidate, Some(centre), &in_force);
            assert_eq!(a, b, "cycle end {i}");
            assert_eq!(warm, cold);
            refused += a.refused.is_some() as u32;
            in_force = a.applied.unwrap_or(in_force);
            // The cycle with the applied gains cost what the nominal model predicts at the
            // plant of no grid point the scenario has (delta_stiffness = +73 N/m).
            let env = s.envelope.unwrap();
            let plant = (73.0 / 158.0, -0.031 / 0.0753);
            if let Ok(q) = env.predict(&m, &REFERENCE, &COST, &in_force, warm.reset(), plant) {
                warm.observe_cost(&in_force, q);
                cold.observe_cost(&in_force, q);
            }
        }
        cold_made += cold.predictions.get_mut().made;
        let warm_made = warm.predictions.get_mut().made;
        println!("{warm_made} predicted cycles made keeping them across cycle ends, {cold_made} forgetting them; {refused} of 12 refused");
        assert!(refused >= 4, "{refused}");
        assert!(
            warm_made < cold_made && warm_made > 0,
            "{warm_made} predicted cycles made keeping them, {cold_made} forgetting them"
        );
        let mode = SafeguardMode::ProjectCentre;
        let candidate = Gains::from_array(std::array::from_fn(|j| n[j] * 3.0));
        // Another reset state is another key: the same admission as made afresh.
        for sg in [&mut warm, &mut cold] {
            sg.set_reset(1.2e-5, 0.0);
        }
        cold.predictions = RefCell::default();
        let before = warm.predictions.get_mut().made;
        assert_eq!(
            warm.admit(&ctx, mode, candidate, None, &in_force),
            cold.admit(&ctx, mode, candidate, None, &in_force)
        );
        assert!(warm.predictions.get_mut().made > before);
        // Another cost is another context: nothing kept for the first is used for it (every
        // prediction this cycle end holds was made for it).
        let terminal = Cost {
            kind: crate::cost::CostKind::Terminal,
            ..COST
        };
        let other = Context {
            cost: &terminal,
            ..ctx
        };
        cold.predictions = RefCell::default();
        let before = warm.predictions.get_mut().made;
        assert_eq!(
            warm.admit(&other, mode, candidate, None, &in_force),
            cold.admit(&other, mode, candidate, None, &in_force)
        );
        let kept = warm.predictions.get_mut();
        assert!(kept.before.is_empty() && !kept.now.is_empty());
        assert_eq!(kept.made - before, kept.now.len() as u64);
    }

    #[test]
    fn the_best_cycle_is_the_cheapest_so_far() {
        let (m, _) = lightly_damped();
        let mut sg = Safeguard::new(&m, &REFERENCE, 0.5).unwrap();
        assert_eq!(sg.best(), None);
        let g = Gains {
            k1: -600.0,
            ..NOMINAL
        };
        sg.observe_cost(&NOMINAL, 2.0);
        sg.observe_cost(&g, 3.0);
        assert_eq!(
            sg.best(),
            Some(&Best {
                gains: NOMINAL,
                q: 2.0
            })
        );
        sg.observe_cost(&g, 1.0);
        assert_eq!(sg.best(), Some(&Best { gains: g, q: 1.0 }));
        let fresh = Safeguard::new(&m, &REFERENCE, 0.5).unwrap();
        let mut bad = sg.clone();
        bad.best = Some(Best {
            gains: g,
            q: f64::NAN,
        });
        assert!(bad
            .check_restored(&fresh)
            .unwrap_err()
            .contains("best cycle"));
        assert!(sg.check_restored(&fresh).is_ok());
    }

    #[test]
    fn a_restored_safeguard_is_checked_against_the_settings() {
        let m = model(316.0);
        let fresh = Safeguard::new(&m, &REFERENCE, 0.5).unwrap();
        assert!(fresh.check_restored(&fresh).is_ok());
        let mut edges = fresh.clone();
        edges.edges = [Some(1.5), None];
        assert!(edges.check_restored(&fresh).unwrap_err().contains("edges"));
        let mut margin = fresh.clone();
        margin.limit.margin = 0.6;
        assert!(margin
            .check_restored(&fresh)
            .unwrap_err()
            .contains("sampled-data limit"));
        let mut step = fresh.clone();
        step.installed_at = Some(-1.0);
        assert!(step
            .check_restored(&fresh)
            .unwrap_err()
            .contains("installed_at"));
        // The gains in force were checked at the step they were installed at.
        let mut sg = fresh.clone();
        sg.set_step(Some(1e-4));
        sg.installed();
        assert!(sg.check_in_force(&NOMINAL).is_ok());
        assert!(sg
            .check_in_force(&UNSTABLE)
            .unwrap_err()
            .contains("applied gains"));
        // Installed at a step the gains do not resolve: refused, naming the margin.
        sg.set_step(Some(1.0));
        sg.installed();
        assert!(sg
            .check_in_force(&NOMINAL)
            .unwrap_err()
            .contains("sampled_margin"));
    }
}
