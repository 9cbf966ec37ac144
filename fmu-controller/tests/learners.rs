//! The normalised learners (2 and 3) and external gains through the FMU (safe-Rust co-simulation at h = 1e-4):
//! parameter checks, the safeguard at every cycle, external gains at cycle boundaries, and a
//! short benchmark that asserts the ordering of the learners it measures.
use crate::common::*;
use fmi2_slave::{Instance, Model};
use fmu_controller::gains::Gains;
use fmu_controller::{vr, Controller};

const H: f64 = 1e-4;

/// Q/Q(1) per cycle, the applied gains, the controller's refusal count and the refusals by
/// Theorem 1 or the sampled-data limit (from the log), for `extra` controller parameters on the
/// paper's uncertainty scenario.
fn run(extra: Vec<P>, cycles: usize) -> (Vec<f64>, Vec<[f64; 4]>, i32, usize) {
    let mut l = Loop::new(H, UNCERTAIN_PLANT, &with(uncertain_bounds(), extra));
    l.controller
        .set_debug_logging(true, &["logEvents"])
        .unwrap();
    let (mut j, mut applied) = (vec![], vec![]);
    for _ in 0..cycles {
        applied.push(l.gains());
        l.cycle(0).expect("cycle runs");
        j.push(l.controller_real(vr::Q));
    }
    let q1 = j[0];
    let rejections = l.controller.values().i(vr::REJECTIONS);
    let other = l
        .messages()
        .iter()
        .filter(|m| {
            m.contains("candidate refused")
                && ["not Hurwitz", "not positive", "sampled_margin"]
                    .iter()
                    .any(|w| m.contains(w))
        })
        .count();
    (
        j.iter().map(|q| q / q1).collect(),
        applied,
        rejections,
        other,
    )
}

fn first_below(j: &[f64], x: f64) -> Option<usize> {
    j.iter().position(|v| *v <= x).map(|i| i + 1)
}

#[test]
fn bad_learning_parameters_are_refused_at_initialization() {
    for (params, needle) in [
        (
            vec![
                P::I("learner", 2),
                P::R("es_w_K1", 0.5),
                P::R("es_w_K2", 1.0),
                P::R("es_w_K3", 1.5),
            ],
            "collide",
        ),
        (vec![P::I("learner", 3), P::I("ls_window", 3)], "window"),
        (vec![P::I("learner", 7)], "learner = 7"),
    ] {
        let mut c = Instance::<Controller, Log>::new(
            "c",
            fmi2_slave::instance::guid_of::<Controller>(),
            Log::default(),
            false,
        )
        .map_err(|e| e.1)
        .unwrap();
        c.setup_experiment(None, 0.0, None).unwrap();
        let mut refused_at_set = false;
        for p in &params {
            match p {
                // Integer codes carry min/max: a value outside is refused by the set itself.
                P::I(n, x) => {
                    if c.set_integer(&[Controller::INFO.by_name(n).unwrap().vr], &[*x])
                        .is_err()
                    {
                        let last = c
                            .sink()
                            .0
                            .borrow()
                            .last()
                            .map(|m| m.2.clone())
                            .unwrap_or_default();
                        assert!(
                            last.contains(&format!("'{n}'")) && last.contains("outside"),
                            "{last}"
                        );
                        refused_at_set = true;
                        break;
                    }
                }
                P::R(n, x) => c
                    .set_real(&[Controller::INFO.by_name(n).unwrap().vr], &[*x])
                    .unwrap(),
                P::B(..) => unreachable!(),
            }
        }
        if refused_at_set {
            continue;
        }
        assert!(c.enter_initialization_mode().is_err() || c.exit_initialization_mode().is_err());
        let log: Vec<String> = c.sink().0.borrow().iter().map(|m| m.2.clone()).collect();
        assert!(log.iter().any(|m| m.contains(needle)), "{needle}: {log:?}");
    }
}

/// h·ρ(Ã_r) of gains `g` in the paper's uncertainty scenario (robust term at its bound).
fn sampled_rate(g: &[f64; 4]) -> f64 {
    let s = controller_settings(&uncertain_bounds());
    let bound = s.model.largest_bound(&s.reference);
    H * Gains::from_array(*g).robust_rate(bound).unwrap()
}

#[test]
fn normalised_learners_never_apply_inadmissible_gains_and_report_the_centre() {
    for kind in [2, 3] {
        // The learners' own θ box keeps Theorem 1 and the sampled-data limit: every refusal
        // with the cost bound off would be one of those.
        let (j, applied, rejections, _) =
            run(vec![P::I("learner", kind), P::R("cost_bound", 0.0)], 25);
        assert_eq!(rejections, 0, "learner {kind} proposed inadmissible gains");
        for g in &applied {
            assert!(admissible(g), "learner {kind} applied {g:?}");
            let r = sampled_rate(g);
            assert!(r <= 0.5, "learner {kind} applied {g:?}: h rho = {r}");
        }
        assert!(j.iter().all(|x| x.is_finite()));
    }
    let mut l = Loop::new(
        H,
        UNCERTAIN_PLANT,
        &with(uncertain_bounds(), vec![P::I("learner", 3)]),
    );
    for _ in 0..6 {
        l.cycle(0).unwrap();
    }
    let centre = l.centre();
    assert!(admissible(&centre));
    assert_ne!(
        centre,
        l.gains(),
        "the applied gains carry the dither, the centre does not"
    );
}

#[test]
fn external_gains_apply_at_the_next_cycle_through_the_safeguard() {
    let params = with(
        uncertain_bounds(),
        vec![
            P::B("learning", false),
            P::B("external_gains", true),
            P::R("K1_external", -600.0),
            P::I("safeguard_mode", 1),
        ],
    );
    let mut l = Loop::new(H, UNCERTAIN_PLANT, &params);
    assert_eq!(
        l.gains(),
        [-600.0, -125.0, -26.0, 1.0],
        "applied at initialization"
    );
    let set = |l: &mut Loop, g: [f64; 4]| l.set_external(g).expect("tunable in Step Mode");
    for _ in 0..l.steps_per_cycle() / 2 {
        l.step(false).unwrap();
    }
    let good = [-2000.0, -300.0, -40.0, 2.0];
    set(&mut l, good);
    assert_eq!(
        l.gains(),
        [-600.0, -125.0, -26.0, 1.0],
        "not before the cycle boundary"
    );
    for k in l.steps_per_cycle() / 2..l.steps_per_cycle() {
        l.step(k + 1 == l.steps_per_cycle()).unwrap();
    }
    assert_eq!(l.gains(), good);
    // Not Hurwitz: refused, the last applied gains stay.
    set(&mut l, [-1e6, -1.0, -1.0, 1.0]);
    l.cycle(0).unwrap();
    assert_eq!(l.gains(), good);
    assert!(l.controller.values().b(vr::GAINS_REJECTED));
    assert_eq!(l.controller.values().i(vr::REJECTIONS), 1);
    // A fixed parameter stays refused in Step Mode.
    assert!(l.controller.set_real(&[vr::K1_NOMINAL], &[-1.0]).is_err());
}

/// Gains with θ = ln(K/K_nominal) = (0, 4, −2, θ_k): Hurwitz for every θ_k, with a robust
/// pole that grows like k.
fn fast_robust(theta_k: f64) -> [f64; 4] {
    [
        -500.0,
        -125.0 * 4f64.exp(),
        -26.0 * (-2f64).exp(),
        theta_k.exp(),
    ]
}

/// One cycle at the nominal gains, then `g` through external_gains; Q of the second cycle
/// relative to the first, or the status of the step that failed.
fn external_cycle(g: [f64; 4], margin: f64) -> (Result<f64, fmi2_slave::Status>, Loop) {
    let params = with(
        uncertain_bounds(),
        vec![
            P::B("learning", false),
            P::B("external_gains", true),
            P::R("sampled_margin", margin),
            // The sampled-data limit alone (the cost bound refuses the h rho = 3.2 gains too).
            P::R("cost_bound", 0.0),
            // The refusal keeps the last gains (safeguard mode 1): Q of a cycle that ran them.
            P::I("safeguard_mode", 1),
        ],
    );
    let mut l = Loop::new(H, UNCERTAIN_PLANT, &params);
    for k in 0..l.steps_per_cycle() {
        if k + 1 == l.steps_per_cycle() {
            l.set_external(g).unwrap();
        }
        l.step(k + 1 == l.steps_per_cycle()).unwrap();
    }
    let q1 = l.controller_real(vr::Q);
    let r = l.cycle(0).map(|_| l.controller_real(vr::Q) / q1);
    (r, l)
}

#[test]
fn the_sampled_data_safeguard_refuses_what_diverges_at_this_step() {
    // The measurements behind sampled_margin's default (h = 1e-4 s): Hurwitz gains whose
    // robust pole times h is 0.43 run well, 1.9 makes Q an order of magnitude worse, 3.2
    // closes the plant's gap within the cycle.
    let rates: Vec<f64> = [9.5, 11.0, 11.5]
        .iter()
        .map(|t| sampled_rate(&fast_robust(*t)))
        .collect();
    assert!(
        (rates[0] - 0.43).abs() < 0.02
            && (rates[1] - 1.9).abs() < 0.05
            && (rates[2] - 3.2).abs() < 0.1,
        "{rates:?}"
    );
    let (good, _) = external_cycle(fast_robust(9.5), 0.0);
    let (poor, _) = external_cycle(fast_robust(11.0), 0.0);
    let (good, poor) = (good.unwrap(), poor.unwrap());
    assert!(
        poor > 10.0 * good,
        "Q/Q(1) {poor} at h rho 1.9 vs {good} at 0.43"
    );
    let (crash, _) = external_cycle(fast_robust(11.5), 0.0);
    assert!(
        crash.is_err(),
        "the gap should close with h rho = 3.2 unchecked"
    );
    // With the default margin (0.5) the controller refuses them and keeps the last gains.
    let (kept, l) = external_cycle(fast_robust(11.5), 0.5);
    // (Cycle 1's first step uses the initialization's Taylor derivatives: 2.5e-8 apart.)
    let kept = kept.unwrap();
    assert!(
        (kept - 1.0).abs() < 1e-6,
        "Q/Q(1) = {kept}, gains {:?}",
        l.gains()
    );
    let v = l.controller.values();
    // Refused at the end of cycle 1 and again at the end of cycle 2 (still set).
    assert!(v.b(vr::GAINS_REJECTED) && v.i(vr::REJECTIONS) == 2);
    assert_eq!(l.gains(), [-500.0, -125.0, -26.0, 1.0]);
    assert_eq!(l.candidate(), fast_robust(11.5));
}

#[test]
fn short_benchmark_orders_the_learners() {
    // 20 cycles on the paper's scenario: the window least-squares learner reaches 0.1 Q(1)
    // in at most 5 cycles and at least 3x sooner than the paper-exact law (measured: 3 vs 10),
    // with no gains refused by Theorem 1 or the sampled-data limit (their θ box keeps those;
    // the envelope and the cost bound project some: measured 5 and 18 of 20 cycles' proposals,
    // learners 3 and 2); the paper law has refusals of those.
    let (paper, _, paper_refused, _) = run(vec![], 20);
    let (ls, _, _, ls_refused) = run(vec![P::I("learner", 3)], 20);
    let (es, _, _, es_refused) = run(vec![P::I("learner", 2)], 20);
    let c_paper = first_below(&paper, 0.1).unwrap_or(usize::MAX);
    let c_ls = first_below(&ls, 0.1).expect("window LS reaches 0.1 Q(1) within 20 cycles");
    assert!(
        c_ls <= 5 && 3 * c_ls <= c_paper,
        "window LS {c_ls} vs paper {c_paper}"
    );
    // Cycle 20: learner 3 far below the paper's law and level with learner 2 (measured
    // 1.4e-5, 5.0e-3 and 1.1e-5 of Q(1); learner 3 was at 1.2e-7 before it recorded the gains the
    // safeguard ran instead of its proposals, a lucky walk on mismatched data that the
    // 7-scenario benchmark does not repeat: docs/results.md).
    assert!(
        ls[19] < 0.01 * paper[19] && ls[19] < 2.0 * es[19],
        "{} {} {}",
        ls[19],
        paper[19],
        es[19]
    );
    assert_eq!((ls_refused, es_refused), (0, 0));
    assert!(paper_refused > 0);
}

#[test]
fn learned_centre_is_a_real_optimum_not_a_sampling_artefact() {
    // 40 cycles of learner 3 at h = 1e-4 s, then its dither-free centre run as external gains
    // at h = 1e-4 and 1e-5 s: Q/Q(1) is the same to within 20 % (measured 3.4e-6 and 3.6e-6
    // with the default safeguard), so the learner did not exploit the coarse step's error.
    let mut l = Loop::new(
        H,
        UNCERTAIN_PLANT,
        &with(uncertain_bounds(), vec![P::I("learner", 3)]),
    );
    for _ in 0..40 {
        l.cycle(0).unwrap();
    }
    let centre = l.centre();
    let j_at = |h: f64| {
        let params = with(
            uncertain_bounds(),
            vec![P::B("learning", false), P::B("external_gains", true)],
        );
        let mut l = Loop::new(h, UNCERTAIN_PLANT, &params);
        l.cycle(0).unwrap();
        let q1 = l.controller_real(vr::Q);
        l.set_external(centre).unwrap();
        l.cycle(0).unwrap(); // the event at its end applies the centre
        l.cycle(0).unwrap();
        l.controller_real(vr::Q) / q1
    };
    let (coarse, fine) = (j_at(H), j_at(1e-5));
    assert!(coarse < 1e-4 && fine < 1e-4, "{coarse} {fine}");
    assert!(
        (coarse / fine - 1.0).abs() < 0.2,
        "h = 1e-4: {coarse}, h = 1e-5: {fine}"
    );
}

#[test]
fn gains_applied_at_initialization_are_checked_at_the_first_step() {
    // At initialization the step is not known; the first doStep makes the sampled-data limit
    // known and logs that the gains in force fail it (they stay for the first cycle).
    let g = fast_robust(11.5);
    let params = with(
        uncertain_bounds(),
        vec![
            P::B("learning", false),
            P::B("external_gains", true),
            P::R("K1_external", g[0]),
            P::R("K2_external", g[1]),
            P::R("K3_external", g[2]),
            P::R("k_external", g[3]),
        ],
    );
    let mut l = Loop::new(H, UNCERTAIN_PLANT, &params);
    assert_eq!(l.gains(), g, "Routh-Hurwitz alone at initialization");
    l.controller
        .set_debug_logging(true, &["logEvents"])
        .unwrap();
    l.step(false).unwrap();
    let said = l.messages();
    assert!(
        said.iter()
            .any(|m| m.contains("applied at initialization") && m.contains("sampled_margin")),
        "{said:?}"
    );
    l.step(false).unwrap();
    assert_eq!(l.messages().len(), said.len(), "said once");
}
