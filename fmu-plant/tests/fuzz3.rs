//! The FMI 3.0 fuzz harness (`fmi3_slave::harness`) on the plant (em_actuator) through its FMI 3.0 C
//! ABI (the functions `export_fmi3!` exports from `fmu-plant/cdylib3`): random call sequences,
//! arguments and serialized states (honest and tampered) with the invariants listed there,
//! each call checked against the standard's state table. CI runs a fixed seed and the number of
//! cases of `fmi2_slave::harness::DEFAULT_CASES`; run more with
//! `FUZZ_SEED=<n> FUZZ_CASES=<n> cargo test --release -p fmu-plant --test system fuzz3:: -- --nocapture`.

#[test]
fn random_fmi3_calls_arguments_and_states_break_no_invariant() {
    fmi3_slave::harness::check::<fmu_plant::Plant>("plant (em_actuator)");
}
