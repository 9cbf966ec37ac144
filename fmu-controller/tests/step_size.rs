//! The learning does not depend on the communication step, and the two
//! causal readings of the MES integrator (docs/design.md, "The two readings of the MES integrator") differ as they should.
//!
//! Scenario: the paper's uncertainty (δk = +0.1 %, δη = +1 %, bounds ×2), learning on, the
//! paper's learning parameters, safeguard on.

use crate::common::*;
use fmu_controller::vr as cvr;

const CYCLES: usize = 5;

struct Run {
    /// Gains and candidates of cycles 1 ..= CYCLES + 1, Q and end times of cycles 1 ..= CYCLES.
    gains: Vec<[f64; 4]>,
    candidates: Vec<[f64; 4]>,
    rejected: Vec<bool>,
    q: Vec<f64>,
    ends: Vec<f64>,
}

fn learn(h: f64, mes_integration: i32) -> Run {
    // The law as printed with the Routh–Hurwitz safeguard only (refusals keep the last gains, no
    // envelope), as the independent copy of it in tests/common models: the default's projection
    // and envelope decide by bisection, which a 2.2e-5 change of Q moves by one bisection step.
    let ctrl = with(
        uncertain_bounds(),
        vec![
            P::I("mes_integration", mes_integration),
            P::I("safeguard_mode", 1),
            P::B("envelope", false),
        ],
    );
    let mut lp = Loop::new(h, UNCERTAIN_PLANT, &ctrl);
    let mut run = Run {
        gains: vec![lp.gains()],
        candidates: vec![lp.candidate()],
        rejected: vec![lp.rejected()],
        q: vec![],
        ends: vec![],
    };
    for _ in 0..CYCLES {
        lp.cycle(0).unwrap();
        run.q.push(lp.controller_real(cvr::Q));
        run.ends.push(lp.controller.time());
        run.gains.push(lp.gains());
        run.candidates.push(lp.candidate());
        run.rejected.push(lp.rejected());
    }
    run
}

fn max_rel(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    (0..4)
        .map(|j| ((a[j] - b[j]) / b[j]).abs())
        .fold(0.0, f64::max)
}

#[test]
fn five_learning_cycles_agree_between_h_2e5_and_1e5() {
    let (coarse, fine) = (learn(2e-5, 1), learn(1e-5, 1));
    let mut worst_gain = 0.0f64;
    for c in 0..=CYCLES {
        let dg = max_rel(&coarse.gains[c], &fine.gains[c]);
        let dc = max_rel(&coarse.candidates[c], &fine.candidates[c]);
        let dq = if c < CYCLES {
            format!("{:+.2e}", coarse.q[c] / fine.q[c] - 1.0)
        } else {
            "-".into()
        };
        println!(
            "cycle {}: gains {:?}{} ; rel. diff gains {dg:.2e}, candidate {dc:.2e}; Q(2e-5)/Q(1e-5) - 1 = {dq}",
            c + 1,
            fine.gains[c],
            if fine.rejected[c] { " (candidate refused)" } else { "" },
        );
        assert_eq!(
            coarse.rejected[c],
            fine.rejected[c],
            "cycle {}: refusals differ",
            c + 1
        );
        worst_gain = worst_gain.max(dg).max(dc);
        if c < CYCLES {
            // Measured: +2.2e-5, +2.8e-5, then +8.7e-5 for cycles 3..5 (same gains, Q 138.5).
            assert!(
                (coarse.q[c] / fine.q[c] - 1.0).abs() < 3e-4,
                "cycle {}: Q",
                c + 1
            );
        }
    }
    println!("max relative gain difference over {CYCLES} cycles: {worst_gain:.2e}");
    // Measured: 2.4e-11 for cycle 2 (its gains do not depend on Q with mes_integration = 1),
    // 1.7e-4 from cycle 3 on (they integrate Q(1), which differs by 2.2e-5 between the steps).
    assert!(worst_gain < 1e-3, "gains differ by {worst_gain:e} relative");
}

#[test]
#[allow(clippy::needless_range_loop)] // c indexes the expected and the recorded cycles alike
fn the_two_mes_readings_differ_by_one_cycle_of_delay() {
    let h = 2e-5;
    let (held, finished) = (learn(h, 1), learn(h, 2));
    for (label, run, held_q) in [
        ("1 held Q", &held, true),
        ("2 finished cycle", &finished, false),
    ] {
        // Each run follows its own reading of the law, given the costs it produced.
        let law = LearningLaw {
            held_q,
            ..LearningLaw::paper(held_q)
        };
        let expect = law.prescribe_at(&run.q, &run.ends);
        for c in 0..=CYCLES {
            let what = format!("mes_integration {label}, cycle {}", c + 1);
            assert_close(
                &what,
                &run.candidates[c],
                &expect[c].candidate,
                1e-12,
                &[1.0, 1.0, 1.0, 1e-3],
            );
            assert_close(
                &what,
                &run.gains[c],
                &expect[c].applied,
                1e-12,
                &[1.0, 1.0, 1.0, 1e-3],
            );
        }
    }
    println!("cycle | mes_integration = 1: candidate, Q | mes_integration = 2: candidate, Q");
    for c in 0..=CYCLES {
        let q = |r: &Run| r.q.get(c).map(|q| format!("{q:.4}")).unwrap_or_default();
        println!(
            "{:5} | {:8.2?} {:>9} | {:8.2?} {:>9}",
            c + 1,
            held.candidates[c],
            q(&held),
            finished.candidates[c],
            q(&finished)
        );
    }
    // Cycle 1 is the same in both (nominal gains: the first candidate is refused in both).
    assert_eq!(held.q[0].to_bits(), finished.q[0].to_bits());
    // Reading 1 integrates cycle 1 with Q(0) = 0: the gains of cycle 2 are the bare dither,
    // nominal + a cos(ω t_1). Reading 2 integrates cycle 1 with its own Q(1).
    let law = LearningLaw::paper(true);
    let bare: [f64; 4] = std::array::from_fn(|j| {
        law.nominal[j] + law.amplitudes[j] * (law.frequencies[j] * held.ends[0]).cos()
    });
    assert_close(
        "reading 1, cycle 2",
        &held.candidates[1],
        &bare,
        1e-12,
        &[1.0; 4],
    );
    let shift: Vec<f64> = (0..4)
        .map(|j| (finished.candidates[1][j] - bare[j]).abs() / law.amplitudes[j])
        .collect();
    println!("reading 2 moves the cycle-2 candidate by {shift:.3?} dither amplitudes");
    assert!(
        shift.iter().all(|s| *s > 1.0),
        "reading 2 barely used Q(1): {shift:?}"
    );
    // Measured over these 5 cycles: reading 2's candidates are all refused, so it keeps the
    // nominal gains (Q = 74.0027 every cycle), while reading 1 applies new gains in cycles 2
    // and 3 (Q 90.42, 138.52) and then refuses. Reading 1's candidate of cycle I + 1 uses the
    // costs up to Q(I − 1) only.
    assert!(finished.rejected[1..].iter().all(|r| *r));
    assert!(!held.rejected[1] && !held.rejected[2]);
}
