//! The fuzz harness of the FMI layer (`fmi2_slave::harness`) on the counter (cycle_counter) through its C
//! ABI: random call sequences, arguments and serialized states (honest and tampered) with the
//! invariants listed there. CI runs a fixed seed and number of cases; run more with
//! `FUZZ_SEED=<n> FUZZ_CASES=<n> cargo test --release -p fmu-counter --test fuzz -- --nocapture`.

use fmi2_slave::harness::{fuzz, Config};

#[test]
fn random_calls_arguments_and_states_break_no_invariant() {
    let cfg = Config::from_env(8_000);
    match fuzz::<fmu_counter::Counter>(&cfg) {
        Ok(report) => {
            println!("counter (cycle_counter): {report}");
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
