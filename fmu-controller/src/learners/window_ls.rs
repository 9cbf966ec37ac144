//! Window least-squares extremum seeking with orthogonal ±1 dithers and a trust-region step
//! (learner 3). The plant is deterministic and the cycles restart from the same
//! state, so each cycle is one evaluation of a static map θ ↦ ln J; a model-based step
//! uses every cycle, not only the dither's fundamental.
//!
//! With `probe`, the second cycle runs at the centre of the box (pulled back toward the nominal
//! point until applicable): one space-filling point before the local search, the same prior a
//! sampler uniform in the box starts from. The box the user gives says where the gains may be;
//! with the default box, which reaches further above the nominal gains than below, the centre
//! is a 10-fold better Q in the benchmark's scenarios. The probe is not dithered and does not
//! move the reported centre unless it is the best point.
//!
//! Cycle i runs at θ(i) = c(i) + δ(i)·h(i), where h(i) is a row of the two-level factorial
//! design [H4; −H4] (H4 the 4×4 Hadamard matrix, the fold-over makes every column zero-mean
//! over 8 cycles and the columns mutually orthogonal). After each cycle:
//! 1. y = ln(Q/Q(1)) joins the window of the last W points (θ, y); the best point so far is
//!    kept.
//! 2. If the cycle tested a step, the trust radius ρ follows the ratio r of the achieved to
//!    the predicted decrease of y below the best (the prediction is the linear model's at the
//!    point run, dither included): r ≥ 1/2 grows ρ (×grow, up to ρ_max), r < 1/10 shrinks it
//!    (×shrink, down to ρ_min), in between ρ stays; if the model predicted no decrease, an
//!    improvement keeps ρ and a loss shrinks it. A step judged only by "better than the
//!    best" loses to its own dither; the ratio test does not (measured on the benchmark:
//!    median cycles to 0.1·Q(1) 7 → 4 together with ρ0 = 2).
//! 3. Once the window holds at least 2 points, a least-squares fit y ≈ α + gᵀ(θ − θ_best)
//!    (small ridge) gives the gradient g, and the next centre is θ_best − ρ·g/|g| (clipped
//!    to the box and pulled back toward θ_best until applicable). Before that the centre
//!    stays at the nominal point and the design explores around it.
//! 4. δ = δ0·max(floor, min(1, √J_best)), at most ρ: the dither decays as Q falls.
//!
//! The reported gains are the dither-free centre c.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use super::coords::Coords;
use super::cycle_es::{check_normalised, log_j};
use super::learn::{Applicable, Learn};
use crate::cost::CostError;
use crate::gains::Gains;

const H4: [[f64; 4]; 4] = [
    [1.0, 1.0, 1.0, 1.0],
    [1.0, -1.0, 1.0, -1.0],
    [1.0, 1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0, 1.0],
];

/// Row i of the fold-over design [H4; −H4].
pub fn design_row(i: u32) -> [f64; 4] {
    let r = H4[(i % 4) as usize];
    if (i / 4).is_multiple_of(2) {
        r
    } else {
        r.map(|x| -x)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowLsParams {
    /// Number of past cycles in the least-squares fit (≥ 5)
    pub window: u32,
    /// Initial trust radius ρ0 [θ units]
    pub step: f64,
    pub step_max: f64,
    pub step_min: f64,
    pub grow: f64,
    pub shrink: f64,
    /// δ0 [θ units]
    pub dither: f64,
    /// floor of the dither factor min(1, √J_best)
    pub dither_floor: f64,
    /// Probe the centre of the box in the second cycle.
    pub probe: bool,
}

impl WindowLsParams {
    pub fn check(&self) -> Result<(), String> {
        if self.window < 5 || self.window > 64 {
            return Err(format!(
                "least-squares window {} must lie in 5..=64 cycles (5 unknowns: intercept and 4 slopes)",
                self.window
            ));
        }
        if !(self.step_min > 0.0
            && self.step_min <= self.step
            && self.step <= self.step_max
            && self.step_max.is_finite())
        {
            return Err(format!(
                "trust radii must satisfy 0 < min {} <= initial {} <= max {} < inf",
                self.step_min, self.step, self.step_max
            ));
        }
        if !(self.grow >= 1.0 && self.grow.is_finite() && self.shrink > 0.0 && self.shrink < 1.0) {
            return Err(format!(
                "trust-region factors need grow >= 1 (got {}) and 0 < shrink < 1 (got {})",
                self.grow, self.shrink
            ));
        }
        if !(self.dither > 0.0 && self.dither.is_finite() && self.dither_floor >= 0.0) {
            return Err(format!(
                "dither {} must be positive and its floor {} >= 0",
                self.dither, self.dither_floor
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WindowLs {
    pub params: WindowLsParams,
    pub coords: Coords,
    /// The dither-free centre of the running cycle (applicable).
    pub centre: [f64; 4],
    /// θ of the running cycle.
    pub applied: [f64; 4],
    /// Trust radius.
    pub rho: f64,
    pub i: u32,
    /// Did the running cycle test a model step (as opposed to pure exploration)?
    stepped: bool,
    window: Vec<([f64; 4], f64)>,
    pub best: Option<([f64; 4], f64)>,
    pub q_first: Option<f64>,
    /// The last gradient estimate (in ln J per θ unit).
    pub gradient: Option<[f64; 4]>,
    /// The linear model's prediction of y at the running cycle's θ, if it tests a step.
    predicted: Option<f64>,
}

/// Trust-region ratio thresholds: grow at or above, shrink below.
const RATIO_GROW: f64 = 0.5;
const RATIO_SHRINK: f64 = 0.1;

/// Least-squares slope of y ≈ α + gᵀ(θ − θ_ref) over `points`, with a small ridge on g:
/// with 5 or more points in general position the least-squares gradient, with 2 to 4 the
/// (nearly) minimum-norm one, a simplex gradient in the directions explored so far.
pub fn ls_gradient(points: &[([f64; 4], f64)], reference: &[f64; 4]) -> Option<[f64; 4]> {
    if points.len() < 2 {
        return None;
    }
    let mut a = SMatrix::<f64, 5, 5>::zeros();
    let mut b = SVector::<f64, 5>::zeros();
    for (th, y) in points {
        let x = SVector::<f64, 5>::from([
            1.0,
            th[0] - reference[0],
            th[1] - reference[1],
            th[2] - reference[2],
            th[3] - reference[3],
        ]);
        a += x * x.transpose();
        b += x * *y;
    }
    let scale = (1..5).map(|j| a[(j, j)]).sum::<f64>() / 4.0;
    for j in 1..5 {
        a[(j, j)] += 1e-6 * scale.max(1e-300);
    }
    let sol = a.lu().solve(&b)?;
    let g = [sol[1], sol[2], sol[3], sol[4]];
    g.iter().all(|x| x.is_finite()).then_some(g)
}

impl WindowLs {
    pub fn new(params: WindowLsParams, coords: Coords) -> Result<WindowLs, String> {
        params.check()?;
        Ok(WindowLs {
            params,
            coords,
            centre: [0.0; 4],
            applied: [0.0; 4], // the first cycle runs at the nominal gains: Q(1)
            rho: params.step,
            i: 0,
            stepped: false,
            window: Vec::new(),
            best: None,
            q_first: None,
            gradient: None,
            predicted: None,
        })
    }

    /// The running cycle cost `q` (finite, ≥ 0; checked by the caller): learn and return θ
    /// of the next cycle (applicable).
    pub fn finish_cycle(&mut self, q: f64, applicable: Applicable) -> [f64; 4] {
        let p = self.params;
        let q1 = *self.q_first.get_or_insert(q);
        let y = log_j(q, q1);
        self.window.push((self.applied, y));
        if self.window.len() > p.window as usize {
            self.window.remove(0);
        }
        let before = self.best.map(|(_, yb)| yb);
        if before.is_none_or(|yb| y < yb) {
            self.best = Some((self.applied, y));
        }
        if let (true, Some(yb), Some(pred)) = (self.stepped, before, self.predicted) {
            let (want, got) = (yb - pred, yb - y);
            // The model predicted no decrease (the dither can outweigh the step): a lucky
            // improvement says nothing about the radius, keep it; a loss shrinks it.
            let ratio = if want > 1e-12 {
                got / want
            } else if got > 0.0 {
                (RATIO_GROW + RATIO_SHRINK) / 2.0
            } else {
                0.0
            };
            if ratio >= RATIO_GROW {
                self.rho = (self.rho * p.grow).min(p.step_max);
            } else if ratio < RATIO_SHRINK {
                self.rho = (self.rho * p.shrink).max(p.step_min);
            }
        }
        let (best, y_best) = self.best.expect("set above");
        if p.probe && self.window.len() == 1 {
            let c = &self.coords;
            let mid: [f64; 4] = std::array::from_fn(|j| 0.5 * (c.lo[j] + c.hi[j]));
            let probe = c.backtrack(&best, &mid, applicable);
            if probe != best {
                self.applied = probe;
                return probe;
            }
        }
        self.gradient = ls_gradient(&self.window, &best);
        self.stepped = false;
        self.predicted = None;
        self.centre = best;
        let mut slope = None;
        if let Some(mut g) = self.gradient {
            // Project onto the box: no push against an active bound.
            for j in 0..4 {
                let c = &self.coords;
                if (best[j] >= c.hi[j] && g[j] < 0.0) || (best[j] <= c.lo[j] && g[j] > 0.0) {
                    g[j] = 0.0;
                }
            }
            let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm > 1e-12 {
                let target: [f64; 4] = std::array::from_fn(|j| best[j] - self.rho * g[j] / norm);
                self.centre = self.coords.backtrack(&best, &target, applicable);
                self.stepped = self.centre != best;
            }
            slope = Some(g);
        }
        let delta = (p.dither * (y_best.exp().sqrt().min(1.0)).max(p.dither_floor)).min(self.rho);
        self.i += 1;
        let h = design_row(self.i - 1);
        let target: [f64; 4] = std::array::from_fn(|j| self.centre[j] + delta * h[j]);
        self.applied = self.coords.backtrack(&self.centre, &target, applicable);
        if let (true, Some(g)) = (self.stepped, slope) {
            self.predicted = Some(
                y_best
                    + (0..4)
                        .map(|j| g[j] * (self.applied[j] - best[j]))
                        .sum::<f64>(),
            );
        }
        self.applied
    }
}

impl Learn for WindowLs {
    fn next(&mut self, _t: f64, q: f64, applicable: Applicable) -> Result<Gains, CostError> {
        let theta = self.finish_cycle(CostError::check(q)?, applicable);
        Ok(self.coords.gains(&theta))
    }

    fn centre(&self) -> Gains {
        self.coords.gains(&self.centre)
    }

    /// The window records the θ that runs: where the safeguard refused the proposal and
    /// projected it, the cost that comes back is the projected gains' (without this the fit
    /// paired the proposals with the projected gains' costs: on a campaign draw with the
    /// integral cost every proposal from cycle 3 on was refused, the proposals wandered to the
    /// faces of the box while the gains that ran stayed put, and the regret stalled at 0.44).
    /// A cycle whose gains the safeguard changed (a step, a dither or the probe it would not
    /// take) tests no model step, so the trust-region ratio test skips it, and the radius
    /// shrinks as after a failed step: what was proposed went too far (without the shrink the
    /// same refused step was proposed again every cycle and the gains that ran stood still).
    /// Gains the safeguard applies pass Theorem 1, so θ exists.
    fn runs_with(&mut self, g: &Gains) {
        if *g == self.coords.gains(&self.applied) {
            return;
        }
        let theta = self.coords.theta(g);
        debug_assert!(theta.is_some(), "gains in force {g:?} with a wrong sign");
        if let Some(theta) = theta {
            self.applied = self.coords.clip(&theta);
            self.stepped = false;
            self.predicted = None;
            self.rho = (self.rho * self.params.shrink).max(self.params.step_min);
        }
    }

    /// The running θ is that of the gains in force: the gains it names, or θ of those gains
    /// as [`Learn::runs_with`] records them.
    fn check_runs_with(&self, g: &Gains) -> Result<(), String> {
        let recorded = self.coords.theta(g).map(|t| self.coords.clip(&t));
        if *g == self.coords.gains(&self.applied) || recorded == Some(self.applied) {
            Ok(())
        } else {
            Err(format!(
                "the learner's running theta {:?} is not that of the gains in force {g:?}",
                self.applied
            ))
        }
    }

    /// Its box as the settings make it; its counter at most the finished cycles (not on its
    /// probe cycle), its centre and applied θ inside the box, its trust radius non-negative.
    fn check_restored(&self, fresh: &WindowLs, iterations: u32) -> Result<(), String> {
        check_normalised(&self.coords, &fresh.coords, &self.centre, &self.applied)?;
        if self.i > iterations {
            return Err(format!(
                "the learner counts {} cycles, the controller {iterations}",
                self.i
            ));
        }
        if !(self.rho.is_finite() && self.rho >= 0.0) {
            return Err(format!("the learner's trust radius = {}", self.rho));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::coords::tests::{coords, theorem1};
    use super::*;
    use crate::gains::Gains;

    fn params() -> WindowLsParams {
        WindowLsParams {
            window: 8,
            step: 0.5,
            step_max: 2.0,
            step_min: 0.02,
            grow: 2.0,
            shrink: 0.5,
            dither: 0.2,
            dither_floor: 0.1,
            probe: false,
        }
    }

    #[test]
    fn design_is_orthogonal_and_balanced_over_eight_cycles() {
        for j in 0..4 {
            for k in 0..4 {
                let s: f64 = (0..8).map(|i| design_row(i)[j] * design_row(i)[k]).sum();
                assert_eq!(s, if j == k { 8.0 } else { 0.0 });
            }
            assert_eq!((0..8).map(|i| design_row(i)[j]).sum::<f64>(), 0.0);
        }
    }

    #[test]
    fn least_squares_recovers_a_linear_gradient() {
        let g = [-1.5, 0.3, -0.7, 0.05];
        let pts: Vec<_> = (0..6)
            .map(|i| {
                let th: [f64; 4] =
                    std::array::from_fn(|j| 0.1 * design_row(i)[j] + 0.01 * i as f64);
                (th, 2.0 + (0..4).map(|j| g[j] * th[j]).sum::<f64>())
            })
            .collect();
        let est = ls_gradient(&pts, &[0.0; 4]).unwrap();
        for j in 0..4 {
            assert!((est[j] - g[j]).abs() < 1e-4, "{est:?}");
        }
        assert!(ls_gradient(&pts[..1], &[0.0; 4]).is_none());
        // Two points: the gradient along the one explored direction.
        let two = ls_gradient(&pts[..2], &[0.0; 4]).unwrap();
        let d: [f64; 4] = std::array::from_fn(|j| pts[1].0[j] - pts[0].0[j]);
        let along: f64 = (0..4).map(|j| two[j] * d[j]).sum();
        assert!((along - (pts[1].1 - pts[0].1)).abs() < 1e-4, "{along}");
    }

    #[test]
    fn descends_fast_on_a_log_linear_cost_and_stays_admissible() {
        let c = coords();
        let mut ls = WindowLs::new(params(), c).unwrap();
        let cost =
            |th: &[f64; 4]| 74.0 * (-(1.5 * th[0] + 1.0 * th[1] + 0.5 * th[2] + 0.2 * th[3])).exp();
        let mut th = ls.applied;
        let mut reached = None;
        for cycle in 1..=40 {
            if cost(&th) <= 0.1 * 74.0 && reached.is_none() {
                reached = Some(cycle);
            }
            th = ls.finish_cycle(cost(&th), &theorem1);
            assert!(c.applicable(&th, &theorem1) && c.applicable(&ls.centre, &theorem1));
        }
        assert!(reached.unwrap() <= 12, "{reached:?}");
    }

    #[test]
    fn trust_radius_follows_achieved_over_predicted_decrease() {
        let c = coords();
        // ln J linear in θ: every step achieves what the linear model predicts and ρ grows to
        // its largest value, until the box stops the descent (there, steps along the flat
        // directions predict nothing and ρ shrinks again).
        let mut ls = WindowLs::new(params(), c).unwrap();
        let mut th = ls.applied;
        let mut largest: f64 = 0.0;
        for _ in 0..12 {
            let y: f64 = -(0.8 * th[1] + 0.3 * th[2]);
            th = ls.finish_cycle(74.0 * y.exp(), &theorem1);
            largest = largest.max(ls.rho);
        }
        assert_eq!(largest, params().step_max);
        assert!(ls.rho < params().step_max);
        // A bowl with its minimum at 0.2 from the start: steps of ρ ≥ 0.5 overshoot, achieve
        // less than a tenth of the predicted decrease, and ρ shrinks below its start.
        let mut ls = WindowLs::new(params(), c).unwrap();
        let mut th = ls.applied;
        let mut smallest = f64::INFINITY;
        for _ in 0..16 {
            let y: f64 = 10.0 * (th[1] - 0.2).powi(2) + th.iter().map(|x| x * x).sum::<f64>();
            th = ls.finish_cycle(74.0 * y.exp(), &theorem1);
            smallest = smallest.min(ls.rho);
        }
        assert!(smallest < params().step, "{smallest}");
    }

    #[test]
    fn the_window_records_the_gains_that_ran() {
        let c = coords();
        let mut ls = WindowLs::new(params(), c).unwrap();
        let proposed = ls.finish_cycle(1.0, &theorem1);
        let (rho, window) = (ls.rho, ls.window.clone());
        // Admitted as proposed: nothing changes.
        ls.runs_with(&c.gains(&proposed));
        assert_eq!((ls.applied, ls.rho), (proposed, rho));
        assert!(ls.check_runs_with(&c.gains(&proposed)).is_ok());
        // Projected halfway back to the nominal gains: the running θ is the projected point's,
        // no step is tested, the radius shrinks (floored at step_min).
        let ran = c.gains(&proposed.map(|x| 0.5 * x));
        ls.stepped = true;
        ls.predicted = Some(-1.0);
        ls.runs_with(&ran);
        assert_eq!(Some(ls.applied), c.theta(&ran).map(|t| c.clip(&t)));
        assert!(!ls.stepped && ls.predicted.is_none());
        assert_eq!(ls.rho, (rho * params().shrink).max(params().step_min));
        assert!(ls.check_runs_with(&ran).is_ok());
        assert!(ls
            .check_runs_with(&c.gains(&proposed))
            .unwrap_err()
            .contains("running theta"));
        // The cost that comes back is paired with the point that ran.
        ls.finish_cycle(0.5, &theorem1);
        assert_eq!(ls.window.len(), window.len() + 1);
        assert_eq!(
            ls.window.last().unwrap().0,
            c.theta(&ran).map(|t| c.clip(&t)).unwrap()
        );
        let mut floor = ls.clone();
        floor.rho = params().step_min;
        floor.runs_with(&c.gains(&[0.0; 4]));
        assert_eq!(floor.rho, params().step_min);
    }

    #[test]
    fn the_ratio_not_the_improvement_decides_the_radius() {
        // A stepped cycle whose model predicted a decrease of 1 below the best (y = 0):
        // achieving 0.05 of it (an improvement all the same) shrinks ρ, 0.3 keeps it, 0.8
        // grows it; with no predicted decrease, an improvement keeps ρ.
        let run = |predicted: f64, achieved: f64| {
            let mut ls = WindowLs::new(params(), coords()).unwrap();
            ls.finish_cycle(1.0, &theorem1); // Q(1) = 1: y = ln Q
            ls.best = Some(([0.0; 4], 0.0));
            ls.applied = [0.5, 0.5, 0.0, 0.0];
            ls.stepped = true;
            ls.predicted = Some(-predicted);
            ls.rho = 1.0;
            ls.finish_cycle((-achieved).exp(), &theorem1);
            ls.rho
        };
        assert_eq!(run(1.0, 0.05), 0.5);
        assert_eq!(run(1.0, 0.3), 1.0);
        assert_eq!(run(1.0, 0.8), 2.0);
        assert_eq!(run(-0.2, 0.3), 1.0);
        assert_eq!(run(-0.2, -0.3), 0.5);
    }

    #[test]
    fn the_probe_runs_the_box_centre_once_without_moving_the_reported_centre() {
        let c = coords();
        let mut ls = WindowLs::new(
            WindowLsParams {
                probe: true,
                ..params()
            },
            c,
        )
        .unwrap();
        let th = ls.finish_cycle(74.0, &theorem1);
        // The centre of the box (2, 1, 0, 4.5) is applicable: run as it is, undithered.
        assert_eq!(th, [2.0, 1.0, 0.0, 4.5]);
        assert_eq!(ls.centre, [0.0; 4]);
        // It was better: the search continues from it, with the design's dither.
        let th = ls.finish_cycle(7.4, &theorem1);
        assert_eq!(ls.best.unwrap().0, [2.0, 1.0, 0.0, 4.5]);
        assert!(th != [2.0, 1.0, 0.0, 4.5] && c.applicable(&th, &theorem1));
        // A box whose centre is not applicable (K1 far up, K2 and K3 down): pulled back toward
        // the nominal point until it is.
        let skew = Coords::new(
            &Gains::PAPER_NOMINAL,
            [-2.0, -2.0, -2.0, 0.0],
            [8.0, 0.0, 0.0, 0.0],
        )
        .unwrap();
        assert!(!skew.applicable(&[3.0, -1.0, -1.0, 0.0], &theorem1));
        let mut ls = WindowLs::new(
            WindowLsParams {
                probe: true,
                ..params()
            },
            skew,
        )
        .unwrap();
        let th = ls.finish_cycle(74.0, &theorem1);
        assert!(
            skew.applicable(&th, &theorem1) && th != [0.0; 4] && th[0] < 3.0,
            "{th:?}"
        );
    }

    #[test]
    fn parameters_are_checked() {
        assert!(WindowLs::new(
            WindowLsParams {
                window: 4,
                ..params()
            },
            coords()
        )
        .is_err());
        assert!(WindowLs::new(
            WindowLsParams {
                shrink: 1.0,
                ..params()
            },
            coords()
        )
        .is_err());
        assert!(WindowLs::new(
            WindowLsParams {
                step: 3.0,
                ..params()
            },
            coords()
        )
        .is_err());
    }
}
