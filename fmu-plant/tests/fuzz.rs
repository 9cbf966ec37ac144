//! The fuzz harness of the FMI layer (`fmi2_slave::harness`) on the plant (em_actuator) through its C
//! ABI: random call sequences, arguments and serialized states (honest and tampered) with the
//! invariants listed there. CI runs a fixed seed and the number of cases of `fmi2_slave::harness::DEFAULT_CASES`; run more with
//! `FUZZ_SEED=<n> FUZZ_CASES=<n> cargo test --release -p fmu-plant --test system fuzz:: -- --nocapture`.

#[test]
fn random_calls_arguments_and_states_break_no_invariant() {
    fmi2_slave::harness::check::<fmu_plant::Plant>("plant (em_actuator)");
}
