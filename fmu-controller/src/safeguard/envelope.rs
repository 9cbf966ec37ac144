//! The safeguard's physical envelope: a candidate's cycle, predicted on the nominal model at
//! plants within the uncertainty bounds (delta_stiffness_max, delta_damping_max) from the
//! plant's reset state, must keep the gap b + x above `gap_margin` and |i| below
//! `current_max` (docs/design.md, "The safeguard").
//!
//! A plant is a point (s_k, s_η) of the grid of fractions of the bounds
//! ([`Envelope::grid`]). A candidate is held only to the plants where the gains in force keep
//! the predicted cycle inside ([`Envelope::held_plants`]), with the softest plant between two
//! grid points where they still pass, found by bisection and kept while it stays valid
//! ([`Edges`]).

use fmu_plant::physics::{Params, State};
use serde::{Deserialize, Serialize};

use super::projection::bisect;
use crate::continuous;
use crate::cost::Cost;
use crate::gains::Gains;
use crate::law::NominalModel;
use crate::reference::Reference;
use crate::refusal::Refusal;

/// A plant within the uncertainty bounds, as fractions (s_k, s_η) of (delta_stiffness_max,
/// delta_damping_max).
pub type Plant = (f64, f64);

/// The envelope's limits.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub gap_margin: f64,
    pub current_max: f64,
}

/// The predicted cycles' tolerance: the envelope is a margin, not a measurement.
const ENVELOPE_RTOL: f64 = 1e-6;

/// Bisections for the softest plant between two grid points where the gains in force pass
/// (to 2⁻²⁰ of the points' spacing, 4e-5 N/m at paper.json's: with 2⁻⁶, 0.6 N/m, gains 1e-8
/// apart moved that plant by a step and the next candidate's projection with it, 1.2e-5 of Q).
const EDGE_BISECTIONS: u32 = 20;

/// The softest plants between grid points where the gains in force still pass, per damping
/// level (+1, −1), as a fraction of delta_stiffness_max. Part of the FMU state: a restored
/// instance continues bit for bit.
pub type Edges = [Option<f64>; 2];

impl Envelope {
    /// The plants the envelope predicts: the corners of the uncertainty bounds and points
    /// between along delta_stiffness; the nominal plant alone when the bounds are 0. The points
    /// between matter: the gains in force often fail at the softest corner, which then cannot
    /// protect a plant between (measured: a campaign draw at delta_stiffness = -68 N/m with
    /// bounds 158 N/m).
    pub fn grid(model: &NominalModel) -> &'static [Plant] {
        if model.delta_stiffness_max == 0.0 && model.delta_damping_max == 0.0 {
            &[(0.0, 0.0)]
        } else {
            &[
                (1.0, 1.0),
                (1.0, -1.0),
                (0.5, 1.0),
                (0.0, 1.0),
                (-0.25, 1.0),
                (-0.5, 1.0),
                (-0.5, -1.0),
                (-0.75, 1.0),
                (-1.0, 1.0),
                (-1.0, -1.0),
            ]
        }
    }

    /// The check at one plant (`reset`: the plant's reset position and velocity).
    pub fn check(
        &self,
        model: &NominalModel,
        reference: &Reference,
        gains: &Gains,
        reset: [f64; 2],
        plant: Plant,
    ) -> Result<(), Refusal> {
        self.predict(model, reference, &continuous::NO_COST, gains, reset, plant)
            .map(|_| ())
    }

    /// The check at one plant and, if the predicted cycle stays inside, its `cost` Q.
    pub fn predict(
        &self,
        model: &NominalModel,
        reference: &Reference,
        cost: &Cost,
        gains: &Gains,
        reset: [f64; 2],
        (sk, se): Plant,
    ) -> Result<f64, Refusal> {
        let m = model;
        let (dk, de) = (sk * m.delta_stiffness_max, se * m.delta_damping_max);
        let plant = Params {
            spring_stiffness: m.plant.spring_stiffness + dk,
            damping: m.plant.damping + de,
            ..m.plant
        };
        let refusal = |extremes| Refusal::Envelope {
            delta_stiffness: dk,
            delta_damping: de,
            extremes,
            gap_margin: self.gap_margin,
            current_max: self.current_max,
        };
        let Some(i) = plant.holding_current(reset[0]) else {
            return Err(refusal(None));
        };
        let start = State {
            x: reset[0],
            v: reset[1],
            i,
        };
        match continuous::cycle_extremes(&plant, &start, m, reference, gains, cost, ENVELOPE_RTOL) {
            Ok((e, q)) if e.min_gap >= self.gap_margin && e.max_current <= self.current_max => {
                Ok(q)
            }
            Ok((e, _)) => Err(refusal(Some(e))),
            Err(_) => Err(refusal(None)),
        }
    }

    /// The plants the envelope holds a candidate to: those where the gains in force keep the
    /// predicted cycle inside it. The plant runs with those gains, so a plant they already
    /// fail is not where it is (measured: the nominal gains close the gap in the predicted
    /// cycle at delta_stiffness = -158 N/m, and paper.json's bounds reach -316 N/m); a
    /// candidate must not break the envelope where the gains in force keep it.
    ///
    /// Along each damping level, the grid points are in order of delta_stiffness: where the
    /// gains in force pass one point and fail the next softer one, the softest plant between
    /// where they still pass is found by bisection and added. A plant between two points is
    /// otherwise held to neither (measured: the campaign draw at delta_stiffness = -68 N/m,
    /// between the points at -39.5 and -79 N/m, closed the gap under projected gains that
    /// passed every point).
    ///
    /// The plant the gains in force run on lies where every gain applied so far kept it
    /// inside. The edge found for the first gains is therefore kept (in `edges`) while the
    /// gains in force still pass there (they do by construction: each was held to it) and it
    /// still lies between the points where they pass and fail (else it is bisected again),
    /// which also spares 20 predicted cycles a cycle (measured: a learning cycle of paper.json
    /// at 5e-4 s cost 40 ms instead of 4 ms when the edge was bisected anew for every change
    /// of the gains).
    ///
    /// Softest first: where a candidate fails, it mostly fails there, and a verdict stops at
    /// the first failing plant (the projection's bisection makes a dozen verdicts a cycle).
    pub fn held_plants(
        &self,
        model: &NominalModel,
        reference: &Reference,
        in_force: &Gains,
        reset: [f64; 2],
        edges: &mut Edges,
    ) -> Vec<Plant> {
        let costed = self.held_plants_costed(
            model,
            reference,
            &continuous::NO_COST,
            in_force,
            reset,
            edges,
        );
        costed.into_iter().map(|(c, _)| c).collect()
    }

    /// [`Envelope::held_plants`] with the gains in force's predicted `cost` at each (the same
    /// predicted cycles: what the cost bound needs when they are its reference).
    pub fn held_plants_costed(
        &self,
        model: &NominalModel,
        reference: &Reference,
        cost: &Cost,
        in_force: &Gains,
        reset: [f64; 2],
        edges: &mut Edges,
    ) -> Vec<(Plant, f64)> {
        Envelope::held_plants_with(model, edges, |c| {
            self.predict(model, reference, cost, in_force, reset, c)
        })
    }

    /// [`Envelope::held_plants_costed`] with the gains in force's prediction at a plant given
    /// by `predict` (the check and the cost, as [`Envelope::predict`] gives them).
    pub fn held_plants_with(
        model: &NominalModel,
        edges: &mut Edges,
        predict: impl Fn(Plant) -> Result<f64, Refusal>,
    ) -> Vec<(Plant, f64)> {
        let seen = std::cell::RefCell::new(Vec::<(Plant, f64)>::new());
        let passes = |c: Plant| match predict(c) {
            Ok(q) => {
                seen.borrow_mut().push((c, q));
                true
            }
            Err(_) => false,
        };
        let all = Envelope::grid(model);
        let verdicts: Vec<bool> = all.iter().map(|&c| passes(c)).collect();
        let mut kept: Vec<Plant> = all
            .iter()
            .zip(&verdicts)
            .filter(|(_, &ok)| ok)
            .map(|(&c, _)| c)
            .collect();
        for (n, level) in [1.0, -1.0].into_iter().enumerate() {
            let mut series: Vec<(Plant, bool)> = all
                .iter()
                .zip(&verdicts)
                .filter(|((_, se), _)| *se == level)
                .map(|(&c, &ok)| (c, ok))
                .collect();
            series.sort_by(|a, b| b.0 .0.total_cmp(&a.0 .0));
            let Some(w) = series.windows(2).find(|w| w[0].1 && !w[1].1) else {
                // The gains in force pass every point of this level, or none: no edge between.
                edges[n] = None;
                continue;
            };
            // The kept edge must still lie between the points where the gains in force pass and
            // fail (they may have come to pass softer points) and they must pass there.
            if let Some(e) =
                edges[n].filter(|&e| w[1].0 .0 < e && e <= w[0].0 .0 && passes((e, level)))
            {
                kept.push((e, level));
                continue;
            }
            edges[n] = None;
            let inside = bisect(w[0].0 .0, w[1].0 .0, EDGE_BISECTIONS, |s| {
                passes((s, level))
            });
            if inside != w[0].0 .0 {
                edges[n] = Some(inside);
                kept.push((inside, level));
            }
        }
        kept.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.total_cmp(&a.1)));
        // Every kept plant was predicted and passed (a bisection keeps a point it passed).
        let seen = seen.into_inner();
        let bits = |p: &Plant| (p.0.to_bits(), p.1.to_bits());
        kept.into_iter()
            .map(|c| {
                let q = seen
                    .iter()
                    .find(|(p, _)| bits(p) == bits(&c))
                    .map_or(f64::NAN, |s| s.1);
                (c, q)
            })
            .collect()
    }
}
