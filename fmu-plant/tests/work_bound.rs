//! The work of one fmi2DoStep is bounded by the declared ranges alone: `max_substeps` has a
//! maximum, and a communication step that needs more substeps is refused with fmi2Error
//! whatever `rtol` and `max_substep` are. The regression test checks the declared ranges and
//! the refusals; the benchmark (ignored: it measures, it does not assert a time) runs the
//! worst case of each integrator at the range limits:
//!
//! `cargo test --release -p fmu-plant --test system work_bound:: -- --ignored --nocapture`

use std::cell::RefCell;
use std::time::Instant;

use fmi2_slave::{Instance, LogSink, Model, Refused, State as FmiState, Status};
use fmu_plant::{vr, Plant};

#[derive(Default)]
struct Rec(RefCell<Vec<(Status, String)>>);

impl LogSink for Rec {
    fn log(&self, status: Status, _category: &str, message: &str) {
        self.0.borrow_mut().push((status, message.into()));
    }
}

impl Rec {
    fn last(&self) -> String {
        self.0
            .borrow()
            .last()
            .map(|m| m.1.clone())
            .unwrap_or_default()
    }
}

type P = Instance<Plant, Rec>;

fn instantiate() -> P {
    let guid = fmi2_slave::instance::guid_of::<Plant>().to_string();
    P::new("plant", &guid, Rec::default(), false)
        .map_err(|e| e.1)
        .unwrap()
}

fn declared(name: &str) -> (f64, f64) {
    let v = Plant::INFO.by_name(name).expect("declared");
    (
        v.min.unwrap_or(f64::NEG_INFINITY),
        v.max.unwrap_or(f64::INFINITY),
    )
}

/// An initialized plant with these integer and real parameters.
fn started(integers: &[(u32, i32)], reals: &[(u32, f64)]) -> P {
    let mut p = instantiate();
    for &(r, x) in integers {
        p.set_integer(&[r], &[x]).unwrap();
    }
    for &(r, x) in reals {
        p.set_real(&[r], &[x]).unwrap();
    }
    p.setup_experiment(None, 0.0, None).unwrap();
    p.enter_initialization_mode().unwrap();
    p.exit_initialization_mode().unwrap();
    p
}

#[test]
fn the_work_parameters_have_a_bounded_declared_range() {
    let (lo, hi) = declared("max_substeps");
    assert_eq!((lo, hi), (1.0, fmu_plant::MAX_SUBSTEPS_LIMIT as f64));
    let (lo, hi) = declared("rtol");
    assert_eq!((lo, hi), (fmu_plant::adaptive::MIN_RTOL, 1e-3));
    // max_substeps = 2^31 - 1 (the probe's value) is refused where it is set, naming it.
    let mut p = instantiate();
    assert_eq!(
        p.set_integer(&[vr::MAX_SUBSTEPS], &[i32::MAX]),
        Err(Refused::Error)
    );
    assert!(
        p.sink().last().contains("max_substeps"),
        "{}",
        p.sink().last()
    );
    assert_eq!(p.state(), FmiState::Error);
    let mut p = instantiate();
    assert_eq!(p.set_real(&[vr::RTOL], &[1e-15]), Err(Refused::Error));
    assert!(p.sink().last().contains("rtol"), "{}", p.sink().last());
}

#[test]
fn a_step_beyond_the_bound_is_refused_at_the_limits() {
    let limit = fmu_plant::MAX_SUBSTEPS_LIMIT;
    // RK4: a step that needs one substep more than the limit.
    let max_substep = declared("max_substep").0;
    let mut p = started(
        &[(vr::MAX_SUBSTEPS, limit), (vr::INTEGRATOR, 2)],
        &[(vr::MAX_SUBSTEP, max_substep)],
    );
    let h = (limit as f64 + 1.0) * max_substep;
    assert_eq!(p.do_step(0.0, h), Err(Refused::Error));
    assert!(
        p.sink().last().contains("max_substeps"),
        "{}",
        p.sink().last()
    );
    // Dormand-Prince: doStep(0, 1000) needs 2e6 substeps of at most 0.5 ms, more than the limit.
    let mut p = started(
        &[(vr::MAX_SUBSTEPS, limit)],
        &[(vr::RTOL, fmu_plant::adaptive::MIN_RTOL)],
    );
    assert_eq!(p.do_step(0.0, 1000.0), Err(Refused::Error));
    assert!(
        p.sink().last().contains("max_substeps"),
        "{}",
        p.sink().last()
    );
}

/// The slowest doStep the declared ranges allow, per integrator: max_substeps at its maximum
/// and the step that takes every one of them (RK4: h = limit · max_substep at the smallest
/// max_substep; Dormand-Prince: the tightest rtol and a step the bound stops or just allows).
#[test]
#[ignore = "benchmark: prints the worst-case doStep times (docs/design.md)"]
fn benchmark_worst_case_do_step_at_the_range_limits() {
    let limit = fmu_plant::MAX_SUBSTEPS_LIMIT;
    let max_substep = declared("max_substep").0;
    let rtol = fmu_plant::adaptive::MIN_RTOL;
    let mut worst = 0.0f64;
    for (what, integers, reals, h) in [
        (
            "RK4, max_substep at its minimum, h = limit * max_substep",
            vec![(vr::MAX_SUBSTEPS, limit), (vr::INTEGRATOR, 2)],
            vec![(vr::MAX_SUBSTEP, max_substep)],
            limit as f64 * max_substep,
        ),
        (
            "RK4, default max_substep, h = limit * max_substep",
            vec![(vr::MAX_SUBSTEPS, limit), (vr::INTEGRATOR, 2)],
            vec![],
            limit as f64 * fmu_plant::DEFAULT_MAX_SUBSTEP,
        ),
        (
            "Dormand-Prince 8(5) at the tightest rtol, h = 1000 s (refused before integrating)",
            vec![(vr::MAX_SUBSTEPS, limit)],
            vec![(vr::RTOL, rtol)],
            1000.0,
        ),
        (
            "Dormand-Prince 8(5) at the tightest rtol, h = limit * 0.5 ms (the bound stops it)",
            vec![(vr::MAX_SUBSTEPS, limit)],
            vec![(vr::RTOL, rtol)],
            limit as f64 * fmu_plant::adaptive::MAX_SUBSTEP,
        ),
        (
            "Dormand-Prince 8(5) at the default rtol, h = limit * 0.5 ms",
            vec![(vr::MAX_SUBSTEPS, limit)],
            vec![],
            limit as f64 * fmu_plant::adaptive::MAX_SUBSTEP,
        ),
    ] {
        let mut best = f64::INFINITY;
        let mut status = Ok(());
        for _ in 0..3 {
            let mut p = started(&integers, &reals);
            let t0 = Instant::now();
            status = p.do_step(0.0, h);
            best = best.min(t0.elapsed().as_secs_f64());
        }
        worst = worst.max(best);
        println!("{what}: {:.3} s ({status:?}), max_substeps = {limit}", best);
    }
    println!("worst-case doStep at the range limits: {worst:.3} s");
}
