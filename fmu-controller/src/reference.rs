//! The reference trajectory of the simulation section (Assumption 4, `traj_assumption`):
//! the 5th-order polynomial from 0 to `stroke` in `cycle_time`, with zero velocity and
//! acceleration at both ends, held at `stroke` afterwards.
//!
//! x_ref(t) = x_f (10 s³ − 15 s⁴ + 6 s⁵), s = t / t_f.

use serde::{Deserialize, Serialize};

/// x_ref and its first three time derivatives at one instant [m, m/s, m/s², m/s³].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RefPoint {
    pub x: f64,
    pub v: f64,
    pub a: f64,
    pub jerk: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    /// x_f [m]
    pub stroke: f64,
    /// t_f [s]
    pub cycle_time: f64,
}

impl Reference {
    /// The reference at time `t` since the start of the cycle.
    pub fn at(&self, t: f64) -> RefPoint {
        self.curve().at(t)
    }

    /// The polynomial's coefficients, for a caller that evaluates it many times (the
    /// continuous loop, 16 times per solver step).
    pub fn curve(&self) -> Curve {
        let tf = self.cycle_time;
        let xf = self.stroke;
        Curve {
            tf,
            xf,
            v: xf / tf,
            a: xf / (tf * tf),
            jerk: xf / (tf * tf * tf),
        }
    }
}

/// [`Reference`] with the quotients x_f/t_f, x_f/t_f², x_f/t_f³ of its derivatives divided
/// out once: [`Curve::at`] is [`Reference::at`] bit for bit (the same operations on the same
/// numbers) with one division per call instead of four.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Curve {
    tf: f64,
    xf: f64,
    v: f64,
    a: f64,
    jerk: f64,
}

impl Curve {
    /// The reference at time `t` since the start of the cycle.
    pub fn at(&self, t: f64) -> RefPoint {
        let (tf, xf) = (self.tf, self.xf);
        if t < 0.0 {
            return RefPoint::default();
        }
        // The polynomial holds on the closed interval [0, tf] (its jerk at tf is 60 x_f/t_f³,
        // not 0): an integrator's last stage of a cycle evaluates exactly at tf.
        if t > tf {
            return RefPoint {
                x: xf,
                v: 0.0,
                a: 0.0,
                jerk: 0.0,
            };
        }
        let s = t / tf;
        let s2 = s * s;
        RefPoint {
            x: xf * s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
            v: self.v * s2 * (30.0 - 60.0 * s + 30.0 * s2),
            a: self.a * s * (60.0 - 180.0 * s + 120.0 * s2),
            jerk: self.jerk * (60.0 - 360.0 * s + 360.0 * s2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_conditions_and_derivatives() {
        let r = Reference {
            stroke: 5e-4,
            cycle_time: 1.0,
        };
        let p0 = r.at(0.0);
        assert_eq!((p0.x, p0.v, p0.a), (0.0, 0.0, 0.0));
        let pf = r.at(1.0 - 1e-15);
        assert!((pf.x - 5e-4).abs() < 1e-15 && pf.v.abs() < 1e-15 && pf.a.abs() < 1e-12);
        assert_eq!(
            r.at(1.5),
            RefPoint {
                x: 5e-4,
                v: 0.0,
                a: 0.0,
                jerk: 0.0
            }
        );
        // Each derivative is the finite difference of the one before.
        let h = 1e-6;
        for t in [0.1, 0.37, 0.5, 0.9] {
            let (a, b) = (r.at(t - h), r.at(t + h));
            let p = r.at(t);
            assert!(((b.x - a.x) / (2.0 * h) - p.v).abs() < 1e-9 * 1e-3);
            assert!(((b.v - a.v) / (2.0 * h) - p.a).abs() < 1e-9 * 1e-2);
            assert!(((b.a - a.a) / (2.0 * h) - p.jerk).abs() < 1e-9 * 1e-1);
        }
        // Symmetric S-curve: half the stroke at half the time, peak velocity 1.875 x_f / t_f.
        assert!((r.at(0.5).x - 2.5e-4).abs() < 1e-18);
        assert!((r.at(0.5).v - 1.875 * 5e-4).abs() < 1e-15);
    }
}
