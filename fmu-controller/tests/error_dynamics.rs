//! With the nominal model and no uncertainty the input-output linearization
//! is exact, so the tracking error obeys z' = Ã z (eq. `tildea_example`):
//! z(t) = exp(Ã t) z(0), z(0) = (x_start, v_start, −η v_start/m) (the reset current balances
//! the spring, so ẍ(0) = −η v_start/m).
//!
//! Norm: the error of component j is max_t |z_j(t) − z_j^exact(t)| / max_t |z_j^exact(t)|, each
//! component against its own scale over the cycle (max |z1| = 1.25e-5 m, max |z2| = 1e-4 m/s,
//! max |z3| = 2.79e-3 m/s²). A norm relative to |z(t)| at each instant would blow up where a
//! component crosses zero, and one norm over mixed units would hide z1. z3 is the hard one: it
//! is measured as acc − a_ref, where acc = (k(x0 − x) − η v − a i²/(2(b+x)²))/m is a balance of
//! terms of about 4700 m/s² and ∂acc/∂x ≈ 1.9e8 1/s²: a position error of 1e-17 m (1e-12
//! relative) is already 1e-6 of max |z3|.

use crate::common::*;
use fmu_controller::gains::Gains;
use fmu_controller::monolithic::Options;
use fmu_controller::vr as cvr;
use nalgebra::{Matrix3, Vector3};

/// z(0) of the nominal loop from the plant's reset state.
fn z0() -> Vector3<f64> {
    let (p, start) = plant_setup(&[]);
    Vector3::new(start.x, start.v, p.acceleration(&start))
}

/// Component-wise errors (see the module doc) of the sampled z(t_k) against the closed form.
fn errors(a: &Matrix3<f64>, z0: &Vector3<f64>, ts: &[f64], z: &[Vector3<f64>]) -> [f64; 3] {
    let mut scale = [0.0f64; 3];
    let mut err = [0.0f64; 3];
    for (t, zk) in ts.iter().zip(z) {
        let e = exact_z(a, z0, *t);
        for j in 0..3 {
            scale[j] = scale[j].max(e[j].abs());
            err[j] = err[j].max((zk[j] - e[j]).abs());
        }
    }
    [err[0] / scale[0], err[1] / scale[1], err[2] / scale[2]]
}

#[test]
fn closed_form_matches_a_fine_integration_of_the_error_dynamics() {
    // Check the reference itself: Matrix3::exp against RK4 on z' = Ã z with 1e5 steps.
    let a = Gains::PAPER_NOMINAL.tilde_a();
    let z0 = z0();
    assert!(
        (z0[2] - (-7.53 * 1e-4 / 0.27)).abs() < 1e-11,
        "z3(0) = {}",
        z0[2]
    );
    let n = 100_000;
    let dt = 1.0 / n as f64;
    let mut z = z0;
    for k in 1..=n {
        let k1 = a * z;
        let k2 = a * (z + 0.5 * dt * k1);
        let k3 = a * (z + 0.5 * dt * k2);
        let k4 = a * (z + dt * k3);
        z += dt / 6.0 * (k1 + 2.0 * (k2 + k3) + k4);
        if k % 10_000 == 0 {
            let e = exact_z(&a, &z0, k as f64 * dt);
            for j in 0..3 {
                assert!(
                    (z[j] - e[j]).abs() <= 1e-12 * z0.abs().max(),
                    "t = {}: {z:?} vs {e:?}",
                    k as f64 * dt
                );
            }
        }
    }
    // The exact cost of the nominal cycle, in mm units.
    let s = controller_settings(&[P::B("learning", false)]);
    let q = s.cost.quadratic(&exact_z(&a, &z0, 1.0));
    assert!((q - 0.025_692_535).abs() < 1e-9, "exact Q = {q}");
}

#[test]
fn monolithic_loop_follows_the_exact_error_dynamics() {
    let ctrl = [P::B("learning", false)];
    let s = controller_settings(&ctrl);
    let a = s.nominal.tilde_a();
    let z0 = z0();
    let opts = Options {
        output_dt: Some(1e-3),
        ..Options::default()
    };
    let cycle = &monolithic(&[], &ctrl, 1, &opts)[0];
    assert_eq!(cycle.trace.len(), 1001);
    let ts: Vec<f64> = cycle.trace.iter().map(|p| p.t).collect();
    let z: Vec<Vector3<f64>> = cycle
        .trace
        .iter()
        .map(|p| {
            let r = s.reference.at(p.t);
            Vector3::new(p.x - r.x, p.v - r.v, p.acc - r.a)
        })
        .collect();
    let err = errors(&a, &z0, &ts, &z);
    let q_exact = s.cost.quadratic(&exact_z(&a, &z0, 1.0));
    println!(
        "monolithic (rtol 1e-11), 1001 instants: errors z1 {:.2e}, z2 {:.2e}, z3 {:.2e}; Q {:.10} vs exact {:.10} in {} steps",
        err[0], err[1], err[2], cycle.q, q_exact, cycle.steps
    );
    // Measured: 5.9e-9, 8.1e-9, 8.5e-9; Q 0.0256925310 vs 0.0256925353 (1.7e-7 relative).
    for (j, e) in err.iter().enumerate() {
        assert!(
            *e < 1e-6,
            "z{} error {e:e} relative to its max over the cycle",
            j + 1
        );
    }
    assert!(
        ((cycle.q - q_exact) / q_exact).abs() < 1e-6,
        "Q {} vs {q_exact}",
        cycle.q
    );
}

#[test]
fn cosimulated_loop_follows_the_exact_error_dynamics() {
    let ctrl = [P::B("learning", false)];
    let s = controller_settings(&ctrl);
    let a = s.nominal.tilde_a();
    let z0 = z0();
    let h = 1e-5;
    let mut lp = Loop::new(h, &[], &ctrl);
    let rec = lp.cycle(100).unwrap(); // every 1e-3 s, t = 0 .. 0.999
    let z: Vec<Vector3<f64>> = (0..rec.t.len())
        .map(|k| {
            let r = s.reference.at(rec.t[k]);
            Vector3::new(rec.x[k] - r.x, rec.v[k] - r.v, rec.acc[k] - r.a)
        })
        .collect();
    let err = errors(&a, &z0, &rec.t, &z);
    println!(
        "co-simulation h = 1e-5, {} instants: errors z1 {:.2e}, z2 {:.2e}, z3 {:.2e}; Q {}",
        rec.t.len(),
        err[0],
        err[1],
        err[2],
        lp.controller_real(cvr::Q)
    );
    // Measured: 6.4e-8, 3.0e-8, 3.0e-8.
    for (j, e) in err.iter().enumerate() {
        assert!(
            *e < 3e-7,
            "z{} error {e:e} relative to its max over the cycle",
            j + 1
        );
    }
}

/// The monolithic reference against the closed form for a range of tolerances.
#[test]
#[ignore = "study: prints the monolithic reference's accuracy against rtol"]
fn study_monolithic_tolerance() {
    let ctrl = [P::B("learning", false)];
    let s = controller_settings(&ctrl);
    let a = s.nominal.tilde_a();
    let z0 = z0();
    let q_exact = s.cost.quadratic(&exact_z(&a, &z0, 1.0));
    println!("exact Q = {q_exact:.12}");
    println!("   rtol   steps   time      err z1    err z2    err z3    Q");
    for rtol in [1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13] {
        let opts = Options {
            rtol,
            atol: rtol * 1e-3,
            output_dt: Some(1e-3),
        };
        let t0 = std::time::Instant::now();
        let cycle = &monolithic(&[], &ctrl, 1, &opts)[0];
        let elapsed = t0.elapsed();
        let ts: Vec<f64> = cycle.trace.iter().map(|p| p.t).collect();
        let z: Vec<Vector3<f64>> = cycle
            .trace
            .iter()
            .map(|p| {
                let r = s.reference.at(p.t);
                Vector3::new(p.x - r.x, p.v - r.v, p.acc - r.a)
            })
            .collect();
        let e = errors(&a, &z0, &ts, &z);
        println!(
            "{rtol:7.0e} {:7} {:>8.1?}  {:.2e}  {:.2e}  {:.2e}  {:.12} ({:+.1e})",
            cycle.steps,
            elapsed,
            e[0],
            e[1],
            e[2],
            cycle.q,
            cycle.q / q_exact - 1.0
        );
    }
}
