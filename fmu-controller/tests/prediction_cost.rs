//! The time of one predicted cycle of the safeguard's envelope (`Envelope::predict`: the
//! continuous loop over one cycle, fmu_controller::continuous::cycle_extremes): a measurement,
//! not a check. Run it with
//! `cargo test --release -p fmu-controller --test system prediction_cost:: -- --ignored --nocapture`.

use std::time::Instant;

use fmu_controller::gains::Gains;
use fmu_controller::safeguard::envelope::Envelope;

use crate::common::{controller_settings, uncertain_bounds, with};

#[test]
#[ignore = "a measurement: prints the time per predicted cycle"]
fn time_per_predicted_cycle() {
    // paper.json's bounds and cost: the nominal gains and seven others around them (factors
    // on K1, K2, K3, k), each at the envelope's ten plants, from the plant's reset state.
    let settings = controller_settings(&with(uncertain_bounds(), vec![]));
    let env = settings.safeguard.unwrap().envelope.unwrap();
    let (m, r, cost) = (&settings.model, &settings.reference, &settings.cost);
    let reset = [fmu_plant::START.x, fmu_plant::START.v];
    let factors = [
        [1.0, 1.0, 1.0, 1.0],
        [1.5, 1.2, 1.1, 1.0],
        [0.7, 0.9, 1.2, 2.0],
        [2.0, 1.5, 1.0, 0.5],
        [3.0, 2.0, 1.5, 1.0],
        [1.2, 0.8, 0.9, 3.0],
        [5.0, 3.0, 2.0, 1.0],
        [0.5, 0.7, 1.0, 1.5],
    ];
    let n = Gains::PAPER_NOMINAL.as_array();
    let gains: Vec<Gains> = factors
        .iter()
        .map(|f| Gains::from_array(std::array::from_fn(|j| n[j] * f[j])))
        .collect();
    let plants = Envelope::grid(m);
    let run = || {
        let mut inside = 0;
        for g in &gains {
            for &p in plants {
                inside += env.predict(m, r, cost, g, reset, p).is_ok() as usize;
            }
        }
        inside
    };
    let inside = run();
    let count = gains.len() * plants.len();
    let mut rounds = Vec::new();
    for _ in 0..7 {
        let t = Instant::now();
        std::hint::black_box(run());
        rounds.push(t.elapsed().as_secs_f64() / count as f64 * 1e6);
    }
    rounds.sort_by(f64::total_cmp);
    println!(
        "time per predicted cycle: {:.1} µs (median of 7 rounds of {count}, {inside} inside the envelope; fastest {:.1} µs)",
        rounds[3], rounds[0]
    );
}
