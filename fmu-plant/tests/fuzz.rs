//! The fuzz harness of the FMI layer (`fmi2_slave::harness`) on the plant (em_actuator) through its C
//! ABI: random call sequences, arguments and serialized states (honest and tampered) with the
//! invariants listed there. CI runs a fixed seed and number of cases; run more with
//! `FUZZ_SEED=<n> FUZZ_CASES=<n> cargo test --release -p fmu-plant --test fuzz -- --nocapture`.

use fmi2_slave::harness::{fuzz, Config};

#[test]
fn random_calls_arguments_and_states_break_no_invariant() {
    let cfg = Config::from_env(15_000);
    match fuzz::<fmu_plant::Plant>(&cfg) {
        Ok(report) => {
            println!("plant (em_actuator): {report}");
            assert_eq!(report.cases, cfg.cases);
            // The harness reaches what it is for.
            assert!(
                report.honest_continued > 0
                    && report.tampered_refused > 0
                    && report.refused_in_error > 0,
                "{report}"
            );
        }
        Err(e) => panic!("{e}"),
    }
}
