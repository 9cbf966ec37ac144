//! The passive robust controller of Theorem 1 for the actuator, eq. `example_u` with
//! eq. `tildea_example`, built on the nominal model (eq. `linearization_equation`):
//!
//!   x⁽³⁾ = −k/m·ẋ − η/m·ẍ + R·i²/((b+x)·m) − i/(m(b+x))·u  (+ Δb)
//!   u = −m(b+x)/i · (v_s + k/m·ẋ + η/m·ẍ − R·i²/((b+x)·m))
//!       + m(b+x)/i · ∂V/∂z3 · k_r · d2,           d2 = δk_max/m·|ẋ| + δη_max/m·|ẍ|
//!   v_s = x_ref⁽³⁾ + K3·z3 + K2·z2 + K1·z1,      ∂V/∂z3 = 2(P z)₃.

use fmi2_slave::Num;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use fmu_plant::physics::{Params, State};

use crate::gains::Gains;
use crate::reference::{RefPoint, Reference};

/// The controller's model of the plant: the plant's equations with the nominal parameters
/// (eq. `nonlin_model`, shared with the plant FMU) and the uncertainty bounds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NominalModel {
    /// m, R, nominal η and k, x0, a, b
    pub plant: Params,
    /// δk_max [N/m]
    pub delta_stiffness_max: f64,
    /// δη_max [kg/s]
    pub delta_damping_max: f64,
}

/// The measured plant outputs the controller uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// x [m]
    pub x: f64,
    /// ẋ [m/s]
    pub v: f64,
    /// ẍ [m/s²]
    pub acc: f64,
    /// i [A]
    pub i: f64,
}

impl Measurement {
    /// The plant state (x, v, i) the measurement shows.
    pub fn state(&self) -> State {
        State {
            x: self.x,
            v: self.v,
            i: self.i,
        }
    }
}

impl std::fmt::Display for Measurement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "x = {} m, v = {} m/s, acc = {} m/s^2, i = {} A",
            Num(self.x),
            Num(self.v),
            Num(self.acc),
            Num(self.i)
        )
    }
}

impl fmu_plant::rk4::Rk4State for Measurement {
    #[inline]
    fn axpy(&self, h: f64, d: &Measurement) -> Measurement {
        Measurement {
            x: self.x + h * d.x,
            v: self.v + h * d.v,
            acc: self.acc + h * d.acc,
            i: self.i + h * d.i,
        }
    }

    #[inline]
    fn combine(
        &self,
        [a, b, c, d]: [&Measurement; 4],
        f: impl Fn(f64, [f64; 4]) -> f64,
    ) -> Measurement {
        Measurement {
            x: f(self.x, [a.x, b.x, c.x, d.x]),
            v: f(self.v, [a.v, b.v, c.v, d.v]),
            acc: f(self.acc, [a.acc, b.acc, c.acc, d.acc]),
            i: f(self.i, [a.i, b.i, c.i, d.i]),
        }
    }
}

/// The law of eq. `example_u` with everything fixed for a cycle: the nominal model, the
/// reference, the gains in force and their Lyapunov matrix P. The controller's predictions
/// run it along the nominal closed loop ([`crate::closed_loop`]) and under a held voltage
/// ([`crate::held`]).
#[derive(Clone, Copy, Debug)]
pub struct CycleLaw<'a> {
    pub model: &'a NominalModel,
    pub reference: &'a Reference,
    pub gains: &'a Gains,
    pub p: &'a Matrix3<f64>,
}

impl CycleLaw<'_> {
    /// u at reference time τ and measurement y (eq. `example_u`).
    pub fn u(&self, tau: f64, y: &Measurement) -> Result<f64, LawError> {
        self.model
            .control(y, &self.reference.at(tau), self.gains, self.p)
    }
}

/// Where the control law of eq. `example_u` is not defined.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LawError {
    /// b + x ≤ 0: the armature is on the magnet.
    GapClosed { gap: f64 },
    /// i = 0 (or not finite): A = −i/(m(b+x)) is singular.
    NoCurrent { i: f64 },
    /// The law gave a voltage that is not a finite number.
    NotFinite { u: f64 },
}

impl std::fmt::Display for LawError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            LawError::GapClosed { gap } => write!(
                f,
                "the gap b + x = {gap} m is closed: the input-output linearization is singular"
            ),
            LawError::NoCurrent { i } => write!(
                f,
                "coil current i = {i} A: the input-output linearization is singular (A = -i/(m(b+x)))"
            ),
            LawError::NotFinite { u } => write!(f, "the control law gave u = {u}"),
        }
    }
}

/// k/m and η/m of a [`NominalModel`] ([`NominalModel::quotients`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quotients {
    /// k/m [1/s²]
    pub stiffness: f64,
    /// η/m [1/s]
    pub damping: f64,
}

/// z = (x − x_ref, ẋ − ẋ_ref, ẍ − ẍ_ref).
pub fn tracking_error(y: &Measurement, r: &RefPoint) -> Vector3<f64> {
    Vector3::new(y.x - r.x, y.v - r.v, y.acc - r.a)
}

impl NominalModel {
    /// d2(ẋ, ẍ) = δk_max/m·|ẋ| + δη_max/m·|ẍ|, the bound on Δb.
    pub fn uncertainty_bound(&self, y: &Measurement) -> f64 {
        (self.delta_stiffness_max * y.v.abs() + self.delta_damping_max * y.acc.abs())
            / self.plant.mass
    }

    /// The largest d2 along the reference (ẋ = ẋ_ref, ẍ = ẍ_ref) over a cycle, sampled on
    /// 4097 points of [0, t_f] (d2 is smooth there and 0 after t_f): the bound the
    /// sampled-data safeguard assumes.
    pub fn largest_bound(&self, reference: &Reference) -> f64 {
        const N: usize = 4096;
        (0..=N)
            .map(|n| {
                let r = reference.at(reference.cycle_time * n as f64 / N as f64);
                self.uncertainty_bound(&Measurement {
                    v: r.v,
                    acc: r.a,
                    ..Measurement::default()
                })
            })
            .fold(
                0.0,
                |m: f64, x| if x.is_nan() { f64::NAN } else { m.max(x) },
            )
    }

    /// The nominal x⁽³⁾ under voltage u (eq. `linearization_equation` with Δb = 0).
    pub fn jerk(&self, y: &Measurement, u: f64) -> f64 {
        let p = &self.plant;
        let g = p.coil_b + y.x;
        (-p.spring_stiffness * y.v - p.damping * y.acc + p.coil_resistance * y.i * y.i / g
            - y.i * u / g)
            / p.mass
    }

    /// The nominal di/dt under voltage u (paper's state form).
    pub fn current_rate(&self, y: &Measurement, u: f64) -> f64 {
        self.plant.current_rate(
            &State {
                x: y.x,
                v: y.v,
                i: y.i,
            },
            u,
        )
    }

    /// The coil voltage of eq. `example_u`. `Err` names the singularity when the law is not
    /// defined (no current, closed gap).
    pub fn control(
        &self,
        y: &Measurement,
        r: &RefPoint,
        gains: &Gains,
        p: &Matrix3<f64>,
    ) -> Result<f64, LawError> {
        self.control_with(&self.quotients(), y, r, gains, p)
    }

    /// The model's quotients k/m and η/m that [`NominalModel::control`] divides out, for a
    /// caller that evaluates the law many times with one model (the continuous loop).
    pub fn quotients(&self) -> Quotients {
        let pl = &self.plant;
        Quotients {
            stiffness: pl.spring_stiffness / pl.mass,
            damping: pl.damping / pl.mass,
        }
    }

    /// [`NominalModel::control`] with the model's `quotients` given (bit for bit the same
    /// voltage: the same operations on the same numbers).
    pub(crate) fn control_with(
        &self,
        quotients: &Quotients,
        y: &Measurement,
        r: &RefPoint,
        gains: &Gains,
        p: &Matrix3<f64>,
    ) -> Result<f64, LawError> {
        let pl = &self.plant;
        let g = pl.coil_b + y.x;
        if !(g > 0.0) {
            return Err(LawError::GapClosed { gap: g });
        }
        if y.i == 0.0 || !y.i.is_finite() {
            return Err(LawError::NoCurrent { i: y.i });
        }
        let z = tracking_error(y, r);
        let v_s = r.jerk + gains.k3 * z[2] + gains.k2 * z[1] + gains.k1 * z[0];
        let m = pl.mass;
        let scale = m * g / y.i;
        let nominal = -scale
            * (v_s + quotients.stiffness * y.v + quotients.damping * y.acc
                - pl.coil_resistance * y.i * y.i / (g * m));
        let dv_dz3 = 2.0 * (p * z)[2];
        let robust = scale * dv_dz3 * gains.k * self.uncertainty_bound(y);
        let u = nominal + robust;
        if u.is_finite() {
            Ok(u)
        } else {
            Err(LawError::NotFinite { u })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gains::lyapunov_p;

    fn paper() -> NominalModel {
        NominalModel {
            plant: Params::PAPER,
            delta_stiffness_max: 316.0,
            delta_damping_max: 0.15,
        }
    }

    #[test]
    fn the_law_linearizes_the_nominal_model() {
        // Under u, the nominal jerk equals v_s minus the robust term: x⁽³⁾ = v_s − ∂V/∂z3·k·d2.
        let model = paper();
        let gains = Gains::PAPER_NOMINAL;
        let p = lyapunov_p(&gains).unwrap();
        let y = Measurement {
            x: 2e-4,
            v: 1e-3,
            acc: 5e-3,
            i: 3.0,
        };
        let r = RefPoint {
            x: 1.9e-4,
            v: 0.9e-3,
            a: 4e-3,
            jerk: 0.01,
        };
        let u = model.control(&y, &r, &gains, &p).unwrap();
        let z = tracking_error(&y, &r);
        let v_s = r.jerk + gains.k3 * z[2] + gains.k2 * z[1] + gains.k1 * z[0];
        let robust = 2.0 * (p * z)[2] * gains.k * model.uncertainty_bound(&y);
        let jerk = model.jerk(&y, u);
        // The law cancels terms of order R i²/((b+x) m) ≈ 8e5 m/s³: compare at that scale.
        let pl = &model.plant;
        let largest = pl.coil_resistance * y.i * y.i / ((pl.coil_b + y.x) * pl.mass);
        assert!(
            (jerk - (v_s - robust)).abs() <= 1e-13 * largest,
            "{jerk} vs {}",
            v_s - robust
        );
    }

    #[test]
    fn largest_bound_is_at_the_closed_form_extrema() {
        // |ẋ_ref| peaks at 1.875 x_f/t_f (s = 1/2), |ẍ_ref| at (10/√3) x_f/t_f² (s = (3 ∓ √3)/6);
        // with δη_max = 0 the bound is δk_max/m·1.875 x_f/t_f.
        let r = Reference {
            stroke: 5e-4,
            cycle_time: 1.0,
        };
        let model = NominalModel {
            delta_damping_max: 0.0,
            ..paper()
        };
        let exact = 316.0 / 0.27 * 1.875 * 5e-4;
        assert!((model.largest_bound(&r) / exact - 1.0).abs() < 1e-6);
        let model = NominalModel {
            delta_stiffness_max: 0.0,
            ..paper()
        };
        let exact = 0.15 / 0.27 * 10.0 / 3f64.sqrt() * 5e-4;
        assert!((model.largest_bound(&r) / exact - 1.0).abs() < 1e-6);
    }

    #[test]
    fn singular_points_are_errors() {
        let model = paper();
        let gains = Gains::PAPER_NOMINAL;
        let p = lyapunov_p(&gains).unwrap();
        let r = RefPoint::default();
        assert!(model
            .control(
                &Measurement {
                    x: 1e-4,
                    v: 0.0,
                    acc: 0.0,
                    i: 0.0
                },
                &r,
                &gains,
                &p
            )
            .is_err());
        assert!(model
            .control(
                &Measurement {
                    x: -1e-4,
                    v: 0.0,
                    acc: 0.0,
                    i: 1.0
                },
                &r,
                &gains,
                &p
            )
            .is_err());
    }
}
