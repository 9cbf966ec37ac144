//! The controller's output derivatives for the plant's input extrapolation.
//!
//! A co-simulated controller is sampled: between communication points the plant sees
//! u(tc + τ) = u + u̇·τ + ü·τ²/2 (fmi2SetRealInputDerivatives). How u̇ and ü are chosen decides
//! how closely the co-simulation follows the continuous loop (docs/design.md, "Why the controller gives input derivatives"):
//! - [`Extrapolation::Predictive`] (default): integrate the controller's own nominal closed loop
//!   (eq. `linearization_equation` under eq. `example_u`) over the coming step with RK4 and
//!   return the quadratic through u at τ = 0, h/2 and h. The plant then receives the voltage the
//!   continuous controller would apply along the nominal trajectory.
//! - [`Extrapolation::Tangent`]: u̇ along the nominal closed-loop trajectory, ü = 0.
//! - [`Extrapolation::BackwardDifference`]: u̇ = (u_k − u_{k−1})/h, ü = 0 (the tangent at a
//!   cycle reset, where the difference would be a spike).
//!
//! None of them jumps across a cycle reset: all are computed from the new cycle's state.

use fmu_plant::rk4::{self, Rk4State};
use serde::{Deserialize, Serialize};

use crate::law::{CycleLaw, LawError, Measurement};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Extrapolation {
    Predictive,
    Tangent,
    BackwardDifference,
}

impl Extrapolation {
    /// The value of the `u_derivative` parameter.
    pub fn from_code(code: i32) -> Option<Extrapolation> {
        match code {
            1 => Some(Extrapolation::Predictive),
            2 => Some(Extrapolation::Tangent),
            3 => Some(Extrapolation::BackwardDifference),
            _ => None,
        }
    }
}

/// The nominal closed loop: the law along the nominal model's trajectory.
impl CycleLaw<'_> {
    /// ẏ of the nominal closed loop under the voltage u.
    fn closed_loop_rate(&self, y: &Measurement, u: f64) -> Measurement {
        Measurement {
            x: y.v,
            v: y.acc,
            acc: self.model.jerk(y, u),
            i: self.model.current_rate(y, u),
        }
    }

    /// The nominal closed loop from (τ, y), where the voltage is u0, after a time dt: one RK4
    /// step whose first stage reuses u0.
    pub fn predict(
        &self,
        tau: f64,
        y: &Measurement,
        u0: f64,
        dt: f64,
    ) -> Result<Measurement, LawError> {
        rk4::try_step(y, dt, |stage, c, ys| {
            let u = if stage == 0 { u0 } else { self.u(tau + c, ys)? };
            Ok(self.closed_loop_rate(ys, u))
        })
    }

    /// The predicted voltage at τ + h/2 and τ + h: one RK4 step over h to the end, and the
    /// cubic Hermite interpolant of the state at the midpoint, y(h/2) = (y0 + y1)/2 +
    /// h (ẏ0 − ẏ1)/8 (five control-law evaluations in all).
    pub fn predicted_voltages(
        &self,
        tau: f64,
        y: &Measurement,
        u0: f64,
        h: f64,
    ) -> Result<[f64; 2], LawError> {
        let y_end = self.predict(tau, y, u0, h)?;
        let u_end = self.u(tau + h, &y_end)?;
        let (d0, d1) = (
            self.closed_loop_rate(y, u0),
            self.closed_loop_rate(&y_end, u_end),
        );
        let mid = |a: f64, b: f64, da: f64, db: f64| 0.5 * (a + b) + 0.125 * h * (da - db);
        let y_mid = Measurement {
            x: mid(y.x, y_end.x, d0.x, d1.x),
            v: mid(y.v, y_end.v, d0.v, d1.v),
            acc: mid(y.acc, y_end.acc, d0.acc, d1.acc),
            i: mid(y.i, y_end.i, d0.i, d1.i),
        };
        Ok([self.u(tau + 0.5 * h, &y_mid)?, u_end])
    }

    /// (u̇, ü) of the quadratic through the predicted u at τ, τ + h/2 and τ + h.
    pub fn quadratic(
        &self,
        tau: f64,
        y: &Measurement,
        u0: f64,
        h: f64,
    ) -> Result<[f64; 2], LawError> {
        let [u1, u2] = self.predicted_voltages(tau, y, u0, h)?;
        Ok([
            (4.0 * u1 - 3.0 * u0 - u2) / h,
            4.0 * (u2 - 2.0 * u1 + u0) / (h * h),
        ])
    }

    /// u̇ along the nominal closed-loop trajectory (central difference over ±1e-8 s, forward
    /// at the start of a cycle where the reference begins).
    pub fn tangent(&self, tau: f64, y: &Measurement, u0: f64) -> Result<f64, LawError> {
        const EPS: f64 = 1e-8;
        let d = self.closed_loop_rate(y, u0);
        if tau >= EPS {
            Ok(
                (self.u(tau + EPS, &y.axpy(EPS, &d))? - self.u(tau - EPS, &y.axpy(-EPS, &d))?)
                    / (2.0 * EPS),
            )
        } else {
            Ok((self.u(tau + EPS, &y.axpy(EPS, &d))? - u0) / EPS)
        }
    }
}
