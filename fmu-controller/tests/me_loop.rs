//! The masters' Model Exchange loop (`cosim::MeLoop`: both FMUs' states integrated together by
//! ode_solvers' DOP853, the cycle end the controller's time event) through the FMI layer's
//! `Instance`, against the monolithic reference at the same integrator and tolerance (the fair
//! comparison: the same method and the same state vector (x, v, i, cost_integral, τ)):
//! a passive cycle of paper.json with either cost (Q, and x, v, i, u every millisecond), 40
//! learning cycles of learners 1 and 3, and the air gap closing. With the terminal cost the
//! controller's cost_integral has derivative 0 while the reference integrates the integrand
//! anyway, so the error control differs (1018 against 1887 steps); with the integral cost the
//! two take the same steps and Q agrees bit for bit.

use cosim::{MeLoop, MeOptions, Recorder, Safe, Value};
use fmu_controller::monolithic::Options;
use fmu_controller::Controller;
use fmu_plant::Plant;

use crate::common::*;

type Me = MeLoop<Safe<Plant, Log>, Safe<Controller, Log>>;

fn entries(params: &[P]) -> Vec<(&'static str, Value)> {
    params
        .iter()
        .map(|p| match *p {
            P::R(n, x) => (n, Value::Number(x)),
            P::I(n, x) => (n, Value::Number(x as f64)),
            P::B(n, x) => (n, Value::Bool(x)),
        })
        .collect()
}

fn me_loop(plant: &[(&str, f64)], ctrl: &[P], record_every: usize) -> Me {
    let p = Safe::<Plant, Log>::instantiate_me("plant", Log::default(), true).unwrap();
    let c = Safe::<Controller, Log>::instantiate_me("controller", Log::default(), true).unwrap();
    let plant: Vec<(&str, Value)> = plant.iter().map(|(n, x)| (*n, Value::Number(*x))).collect();
    let ctrl = entries(ctrl);
    let mut lp = MeLoop::initialize(
        p,
        c,
        plant.iter().map(|(n, v)| (*n, v)),
        ctrl.iter().map(|(n, v)| (*n, v)),
        MeOptions::default(),
    )
    .unwrap();
    lp.recorder = Some(Recorder::new(&mut lp.controller, record_every, &[]).unwrap());
    lp
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn recorder(lp: &Me) -> &Recorder {
    lp.recorder.as_ref().unwrap()
}

/// A passive cycle of paper.json with each cost: Q within 1e-6 relative of the monolithic
/// reference, and x, v, i, u within 1e-6 of their range every millisecond (the ME loop's
/// samples interpolate its steps, the reference's are DOP853's dense output).
#[test]
fn a_passive_cycle_matches_the_monolithic_reference() {
    for (kind, label) in [(1, "terminal"), (2, "integral")] {
        let ctrl = with(
            uncertain_bounds(),
            vec![P::B("learning", false), P::I("cost_kind", kind)],
        );
        let opts = Options {
            output_dt: Some(1e-3),
            ..Options::default()
        };
        let mono = &monolithic(UNCERTAIN_PLANT, &ctrl, 1, &opts)[0];
        let mut lp = me_loop(UNCERTAIN_PLANT, &ctrl, 1);
        lp.record_dt = Some(1e-3);
        assert_eq!(lp.next_event, Some(1.0), "the first time event is t_f");
        lp.run_cycle().unwrap();
        assert_eq!(lp.next_event, Some(2.0), "the next cycle's end");
        let rec = recorder(&lp);
        let q = rec.cycles[0].q;
        let e = relative(q, mono.q);
        println!(
            "{label} cost: ME loop Q = {q:?}, monolithic {:?}, relative difference {e:.2e}; \
             {} accepted steps (monolithic {}), {} evaluations",
            mono.q, lp.stats.accepted_steps, mono.steps, lp.stats.evaluations
        );
        assert!(e < 1e-6, "{label}: Q {q} vs {}", mono.q);
        // Samples at 1 ms, 2 ms, ..., 999 ms: the reference's trace has 0 and t_f too.
        assert_eq!(rec.trace.len(), 999);
        assert_eq!(mono.trace.len(), 1001);
        let columns = |f: &dyn Fn(&fmu_controller::monolithic::Sample) -> f64| -> Vec<f64> {
            mono.trace[1..1000].iter().map(f).collect()
        };
        let me_columns = [
            rec.trace.iter().map(|r| r.x).collect::<Vec<_>>(),
            rec.trace.iter().map(|r| r.v).collect(),
            rec.trace.iter().map(|r| r.i).collect(),
            rec.trace.iter().map(|r| r.u).collect(),
        ];
        let mono_columns = [
            columns(&|s| s.x),
            columns(&|s| s.v),
            columns(&|s| s.i),
            columns(&|s| s.u),
        ];
        for (r, s) in rec.trace.iter().zip(&mono.trace[1..]) {
            assert!((r.t - s.t).abs() < 1e-12, "sample times {} vs {}", r.t, s.t);
        }
        let worst: Vec<f64> = me_columns
            .iter()
            .zip(&mono_columns)
            .map(|(a, b)| deviation_of_range(a, b))
            .collect();
        println!(
            "{label} cost: largest difference relative to range every ms: x {:.1e}, v {:.1e}, \
             i {:.1e}, u {:.1e}",
            worst[0], worst[1], worst[2], worst[3]
        );
        assert!(worst.iter().all(|&w| w < 1e-6), "{label}: {worst:?}");
    }
}

/// 40 learning cycles of paper.json, learners 1 (the paper's) and 3, against the monolithic
/// reference's learning run. The learning amplifies differences in Q: a passive cycle's Q is
/// fixed only to about 2e-9 by any integrator (the reference's own Q moves by that much from
/// rtol 1e-10 to 1e-13, non-monotonically: the robust term's |ẋ|, |ẍ| make the right-hand
/// side kinked), and the learning law turns that into per-cycle differences of order 1e-4 by
/// cycle 10. The reference at rtol 1e-10 and 1e-12 against itself at 1e-11 is therefore the
/// yardstick: the ME loop at 1e-11 must be no farther from the reference than the reference
/// is from itself, agree to 1e-7 while the amplification has not set in (the first cycles),
/// and learn as much.
///
/// Learner 3 runs with ls_dither 0.3 (its default is 0.15): the yardstick holds only while no
/// discrete decision of the learning (a trust-region ratio test, a bisection step of the
/// safeguard) falls differently in the runs compared. Measured at the default 0.15: one such
/// decision already differs between the reference at rtol 1e-10 or 1e-12 and at 1e-11 (their
/// Q differ by a factor of 49 in one cycle), so the yardstick says nothing there (the ME loop
/// agrees with the reference at 1e-11 to 1.1e-3 per cycle, both end at Q(40) = 3.4e-4 against
/// Q(1) = 74). At 0.3 the reference's own spread is 2.1e-4, the ME loop's 2.1e-5, the first 8
/// cycles within 1e-7. Which run takes which branch at a threshold is not an accuracy the
/// integrator can be asked for.
#[test]
fn forty_learning_cycles_follow_the_monolithic_reference() {
    let worst = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| relative(*x, *y))
            .fold(0.0, f64::max)
    };
    for learner in [1, 3] {
        let mut params = vec![P::I("learner", learner)];
        if learner == 3 {
            params.push(P::R("ls_dither", 0.3));
        }
        let ctrl = with(uncertain_bounds(), params);
        let reference = |rtol: f64| -> Vec<f64> {
            let opts = Options {
                rtol,
                ..Options::default()
            };
            monolithic(UNCERTAIN_PLANT, &ctrl, 40, &opts)
                .iter()
                .map(|c| c.q)
                .collect()
        };
        let mono = reference(1e-11);
        let spread = worst(&reference(1e-10), &mono).max(worst(&reference(1e-12), &mono));
        let mut lp = me_loop(UNCERTAIN_PLANT, &ctrl, 0);
        lp.run_cycles(40).unwrap();
        let q: Vec<f64> = recorder(&lp).cycles.iter().map(|r| r.q).collect();
        let me = worst(&q, &mono);
        let early = (0..40)
            .take_while(|&k| relative(q[k], mono[k]) < 1e-7)
            .count();
        println!(
            "learner {learner}: 40 cycles, Q(1) = {}, Q(40) = {} (monolithic {}); largest relative \
             difference of Q per cycle: ME loop {me:.2e}, the reference's own across rtol \
             1e-10/1e-12 {spread:.2e}; the first {early} cycles within 1e-7; {} accepted steps, {} \
             evaluations",
            q[0], q[39], mono[39], lp.stats.accepted_steps, lp.stats.evaluations
        );
        assert!(me <= spread, "learner {learner}: {me} > {spread}");
        assert!(early >= 3, "learner {learner}: {early}");
        assert!(
            q[39] < 0.05 * q[0] && relative(q[39], mono[39]) <= spread,
            "learner {learner} learned: {} -> {}",
            q[0],
            q[39]
        );
        assert_eq!(lp.stats.time_events, 40);
        assert_eq!(lp.stats.state_events, 0);
    }
}

/// The armature thrown at the magnet (v_start = -0.5 m/s, the gap b = 0.04 mm closes in about
/// 0.1 ms): the loop stops with an error that gives the plant's reason, at any tolerance, and
/// no non-finite value reaches an FMU (the plant would refuse it with fmi2Error and say so).
/// The force a i²/(2 (b + x)²) grows without bound as the gap closes and the plant refuses its
/// outputs and derivatives (fmi2Discard) where it is closed, so every step with a stage past
/// the gap is rejected and the solver's steps shrink towards the magnet until they underflow,
/// with the event indicator about 1e-16 (measured at rtol 1e-11 … 1e-4): the error names the
/// indicator there and the plant's last refusal. (A crossing that a step does land on is a
/// located state event: `cosim/tests/me_mock.rs`.)
#[test]
fn the_air_gap_closing_stops_the_loop_with_its_reason() {
    let ctrl = entries(&[P::B("learning", false)]);
    let plant = [("v_start", Value::Number(-0.5))];
    for rtol in [1e-11, 1e-8, 1e-6, 1e-4] {
        let p = Safe::<Plant, Log>::instantiate_me("plant", Log::default(), true).unwrap();
        let c =
            Safe::<Controller, Log>::instantiate_me("controller", Log::default(), true).unwrap();
        let mut lp = MeLoop::initialize(
            p,
            c,
            plant.iter().map(|(n, v)| (*n, v)),
            ctrl.iter().map(|(n, v)| (*n, v)),
            MeOptions {
                rtol,
                atol: rtol * 1e-3,
                ..MeOptions::default()
            },
        )
        .unwrap();
        let e = lp.run_cycle().expect_err("the gap closes");
        let msg = e.to_string();
        println!("rtol {rtol:e}: {msg}");
        assert!(
            msg.contains("StepSizeUnderflow")
                && msg.contains("plant's event indicators")
                && msg.contains("armature reached the magnet"),
            "{msg}"
        );
        let nonfinite = |log: &Log| log.texts().iter().any(|m| m.contains("not finite"));
        assert!(!nonfinite(lp.plant.sink()) && !nonfinite(lp.controller.sink()));
    }
}
