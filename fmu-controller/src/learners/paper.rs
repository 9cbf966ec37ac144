//! Multi-parametric extremum seeking, eq. `partial_para_estimat`, with the gains update of
//! eq. `gains_update` and the amplitude schedule of the simulation section.
//!
//!   ẋ_j = a_j·sin(ω_j t − π/2)·Q,      δ̂_j(t) = x_j(t) + a_j·sin(ω_j t + π/2)
//!
//! in FMU time t. Q is piecewise constant between cycle ends, so the integral of the sine is
//! taken exactly: ∫ sin(ω t − π/2) dt from t0 to t1 = (sin ω t0 − sin ω t1)/ω.
//! Two causal readings of Q (docs/design.md, "The two readings of the MES integrator"):
//! - [`Integration::HeldQ`] (default): during cycle I, Q is held at the last finished cycle's
//!   value Q(I−1) (zero before the first cycle ends). Causal in real time: the update at every
//!   instant uses only costs already measured. One cycle of delay in the learning loop.
//! - [`Integration::FinishedCycle`]: at the end of cycle I, integrate over the whole finished
//!   cycle with its own Q(I). No delay; identical to continuous integration with Q(I) at the
//!   cycle starts, where δ̂ is sampled.

use std::ops::Range;

use serde::{Deserialize, Serialize};

use super::learn::{Applicable, Learn};
use crate::cost::CostError;
use crate::gains::Gains;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Integration {
    HeldQ,
    FinishedCycle,
}

impl Integration {
    /// The value of the `mes_integration` parameter: 1 held Q, 2 finished cycle.
    pub fn from_code(code: i32) -> Option<Integration> {
        match code {
            1 => Some(Integration::HeldQ),
            2 => Some(Integration::FinishedCycle),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MesParams {
    /// a_K1, a_K2, a_K3, a_k before any schedule step (same units as the gains)
    pub amplitudes: [f64; 4],
    /// ω_1..ω_4 [rad/s]
    pub frequencies: [f64; 4],
    /// The paper's piecewise-constant amplitudes: ×Q(1)/2 once Q ≤ Q(1)/2, ×Q(1)/3 once Q ≤ Q(1)/3.
    pub amplitude_schedule: bool,
    pub integration: Integration,
    /// How the schedule scales the amplitudes.
    #[serde(default)]
    pub schedule: Schedule,
}

/// The amplitude schedule's factors at levels 1 and 2.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Schedule {
    /// The paper's formula as printed: a·Q(1)/2, then a·Q(1)/3 (a reduction only if Q(1) < 2 in
    /// the units of Q; the printed a_K3 = 2·Q(1)/3 is read as 20·Q(1)/3, the same rule as the
    /// other three).
    #[default]
    Literal,
    /// What the text says the schedule does, whatever the units of Q: a/2, then a/3 (a
    /// deviation from the printed formula).
    Relative,
}

impl Schedule {
    /// The value of the `amplitude_schedule_mode` parameter.
    pub fn from_code(code: i32) -> Option<Schedule> {
        match code {
            1 => Some(Schedule::Literal),
            2 => Some(Schedule::Relative),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mes {
    pub params: MesParams,
    /// The integrator states x_j at time `t`.
    pub x: [f64; 4],
    /// The time up to which `x` is integrated [s].
    pub t: f64,
    /// Q used for the integration of the running cycle (HeldQ: the last finished cycle's).
    pub q_held: f64,
    /// Q(1), the cost of the first finished cycle.
    pub q_first: Option<f64>,
    /// Schedule level: 0 initial amplitudes, 1 scaled by Q(1)/2, 2 scaled by Q(1)/3. Latched.
    pub level: u8,
}

impl Mes {
    pub fn new(params: MesParams, t0: f64) -> Mes {
        Mes {
            params,
            x: [0.0; 4],
            t: t0,
            q_held: 0.0,
            q_first: None,
            level: 0,
        }
    }

    /// The amplitudes in force now.
    pub fn amplitudes(&self) -> [f64; 4] {
        let q1 = match self.params.schedule {
            Schedule::Literal => self.q_first,
            Schedule::Relative => self.q_first.map(|_| 1.0),
        };
        let factor = match (self.level, q1) {
            (1, Some(q1)) => q1 / 2.0,
            (2, Some(q1)) => q1 / 3.0,
            _ => 1.0,
        };
        self.params.amplitudes.map(|a| a * factor)
    }

    /// The integrator states at time t ≥ self.t with the current Q and amplitudes.
    fn x_at(&self, t: f64, q: f64) -> [f64; 4] {
        let a = self.amplitudes();
        let mut x = self.x;
        for j in 0..4 {
            let w = self.params.frequencies[j];
            x[j] += a[j] * q * ((w * self.t).sin() - (w * t).sin()) / w;
        }
        x
    }

    /// δ̂_j(t) = x_j(t) + a_j cos(ω_j t), for t ≥ self.t, with the running cycle's Q.
    pub fn estimate(&self, t: f64) -> [f64; 4] {
        let x = match self.params.integration {
            Integration::HeldQ => self.x_at(t, self.q_held),
            // Nothing is integrated before the running cycle's own cost is known.
            Integration::FinishedCycle => self.x,
        };
        let a = self.amplitudes();
        let mut d = [0.0; 4];
        for j in 0..4 {
            d[j] = x[j] + a[j] * (self.params.frequencies[j] * t).cos();
        }
        d
    }

    /// The cycle that ran from `self.t` to `t` finished with cost `q`: integrate over it,
    /// step the amplitude schedule, and return δ̂(t) for the next cycle's gains.
    /// A cost that is not finite is refused and leaves the learner unchanged.
    pub fn finish_cycle(&mut self, t: f64, q: f64) -> Result<[f64; 4], CostError> {
        if !q.is_finite() || q < 0.0 {
            return Err(CostError { q });
        }
        let q_integrated = match self.params.integration {
            Integration::HeldQ => self.q_held,
            Integration::FinishedCycle => q,
        };
        self.x = self.x_at(t, q_integrated);
        self.t = t;
        self.q_held = q;
        let q1 = *self.q_first.get_or_insert(q);
        if self.params.amplitude_schedule {
            let level = if q <= q1 / 3.0 {
                2
            } else if q <= q1 / 2.0 {
                1
            } else {
                0
            };
            self.level = self.level.max(level);
        }
        Ok(self.estimate(t))
    }
}

/// The paper's law as a learner: the gains are nominal + δ̂ at each cycle start (eq.
/// `gains_update`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Paper {
    pub mes: Mes,
    pub nominal: Gains,
}

impl Paper {
    fn offset(&self, delta: [f64; 4]) -> Gains {
        let n = self.nominal.as_array();
        Gains::from_array(std::array::from_fn(|j| n[j] + delta[j]))
    }
}

impl Learn for Paper {
    fn first(&self, t0: f64) -> Option<Gains> {
        Some(self.offset(self.mes.estimate(t0)))
    }

    /// The paper's law proposes what eq. `partial_para_estimat` gives: admissibility is the
    /// safeguard's to judge.
    fn next(&mut self, t: f64, q: f64, _applicable: Applicable) -> Result<Gains, CostError> {
        let delta = self.mes.finish_cycle(t, q)?;
        Ok(self.offset(delta))
    }

    /// nominal + x, the integrator states.
    fn centre(&self) -> Gains {
        self.offset(self.mes.x)
    }

    /// The integrator states become g − nominal in `which`; the others are left bit for bit.
    fn pull_centre(&mut self, g: &Gains, which: Range<usize>) {
        let (g, n) = (g.as_array(), self.nominal.as_array());
        for j in which {
            self.mes.x[j] = g[j] - n[j];
        }
    }

    fn amplitude_level(&self) -> u8 {
        self.mes.level
    }

    /// The parameters and nominal gains the settings make; a schedule level and Q(1) that
    /// fit the finished cycles; finite time and held cost.
    fn check_restored(&self, fresh: &Paper, iterations: u32) -> Result<(), String> {
        let m = &self.mes;
        if m.params != fresh.mes.params || self.nominal != fresh.nominal {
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
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(integration: Integration, schedule: bool) -> MesParams {
        MesParams {
            amplitudes: [200.0, 120.0, 20.0, 0.2],
            frequencies: [7.5, 5.3, 5.1, 6.1],
            amplitude_schedule: schedule,
            schedule: Schedule::Literal,
            integration,
        }
    }

    #[test]
    fn first_estimate_is_the_dither_amplitude() {
        let m = Mes::new(params(Integration::HeldQ, true), 0.0);
        assert_eq!(m.estimate(0.0), [200.0, 120.0, 20.0, 0.2]);
    }

    #[test]
    #[allow(clippy::needless_range_loop)] // j indexes the amplitudes, frequencies and d alike
    fn exact_integral_matches_fine_quadrature() {
        let mut m = Mes::new(params(Integration::FinishedCycle, false), 0.0);
        let d = m.finish_cycle(1.0, 0.7).unwrap();
        // ∫0^1 a sin(ω t − π/2) Q dt by the midpoint rule with 1e6 intervals.
        for j in 0..4 {
            let (a, w) = (m.params.amplitudes[j], m.params.frequencies[j]);
            let n = 1_000_000;
            let quad: f64 = (0..n)
                .map(|k| {
                    a * (w * (k as f64 + 0.5) / n as f64 - std::f64::consts::FRAC_PI_2).sin() * 0.7
                })
                .sum::<f64>()
                / n as f64;
            assert!(
                (m.x[j] - quad).abs() < 1e-9 * a,
                "j = {j}: {} vs {quad}",
                m.x[j]
            );
            assert!(
                (d[j] - (quad + a * (w * 1.0 + std::f64::consts::FRAC_PI_2).sin())).abs()
                    < 1e-9 * a
            );
        }
    }

    #[test]
    fn held_q_lags_one_cycle() {
        let mut held = Mes::new(params(Integration::HeldQ, false), 0.0);
        let mut fin = Mes::new(params(Integration::FinishedCycle, false), 0.0);
        held.finish_cycle(1.0, 3.0).unwrap();
        assert_eq!(held.x, [0.0; 4], "Q before the first cycle end is zero");
        fin.finish_cycle(1.0, 3.0).unwrap();
        assert!(fin.x.iter().all(|&x| x != 0.0));
    }

    #[test]
    fn schedule_switches_at_half_and_third_and_latches() {
        let mut m = Mes::new(params(Integration::HeldQ, true), 0.0);
        m.finish_cycle(1.0, 0.06).unwrap();
        assert_eq!(m.level, 0);
        m.finish_cycle(2.0, 0.031).unwrap(); // above Q(1)/2 = 0.03
        assert_eq!(m.level, 0);
        m.finish_cycle(3.0, 0.03).unwrap(); // = Q(1)/2
        assert_eq!(m.level, 1);
        assert!((m.amplitudes()[0] - 200.0 * 0.03).abs() < 1e-12);
        m.finish_cycle(4.0, 0.05).unwrap(); // latched
        assert_eq!(m.level, 1);
        m.finish_cycle(5.0, 0.02).unwrap(); // = Q(1)/3
        assert_eq!(m.level, 2);
        assert!((m.amplitudes()[3] - 0.2 * 0.02).abs() < 1e-15);
        let mut off = Mes::new(params(Integration::HeldQ, false), 0.0);
        off.finish_cycle(1.0, 0.06).unwrap();
        off.finish_cycle(2.0, 0.001).unwrap();
        assert_eq!(off.amplitudes(), off.params.amplitudes);
    }

    #[test]
    fn non_finite_cost_leaves_the_learner_unchanged() {
        let mut m = Mes::new(params(Integration::FinishedCycle, true), 0.0);
        m.finish_cycle(1.0, 0.5).unwrap();
        let before = m.clone();
        assert!(m.finish_cycle(2.0, f64::NAN).is_err());
        assert!(m.finish_cycle(2.0, f64::INFINITY).is_err());
        assert_eq!(m, before);
    }

    #[test]
    fn averaged_update_descends_a_known_quadratic() {
        // Q(β) = Σ (β_j − β*_j)² / s_j², evaluated at the dithered gains of each "cycle"; with
        // the cycle much shorter than the dither period the law behaves like continuous MES and
        // the average of δ̂ must approach β*.
        let target = [30.0, -20.0, 5.0, 0.1];
        let scales = [100.0, 60.0, 10.0, 0.1];
        let p = MesParams {
            amplitudes: [20.0, 12.0, 2.0, 0.02],
            frequencies: [75.0, 53.0, 51.0, 61.0],
            amplitude_schedule: false,
            schedule: Schedule::Literal,
            integration: Integration::FinishedCycle,
        };
        let mut m = Mes::new(p, 0.0);
        let cost = |d: &[f64; 4]| {
            (0..4)
                .map(|j| ((d[j] - target[j]) / scales[j]).powi(2))
                .sum::<f64>()
        };
        let dt = 5e-3;
        let mut d = m.estimate(0.0);
        let q0 = cost(&[0.0; 4]);
        let mut t = 0.0;
        for _ in 0..400_000 {
            let q = cost(&d);
            t += dt;
            d = m.finish_cycle(t, q * 100.0).unwrap();
        }
        let centre: [f64; 4] = m.x;
        let q_end = cost(&centre);
        assert!(
            q_end < 0.05 * q0,
            "Q at the learned centre {q_end} vs at start {q0}: x = {centre:?}"
        );
    }
}
