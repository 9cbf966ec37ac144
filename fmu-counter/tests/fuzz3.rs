//! The FMI 3.0 fuzz harness (`fmi3_slave::harness`) on the counter (cycle_counter) through its FMI 3.0 C
//! ABI (the functions `export_fmi3!` exports from `fmu-counter/cdylib3`): random call sequences,
//! arguments and serialized states (honest and tampered) with the invariants listed there,
//! each call checked against the standard's state table. CI runs a fixed seed and the number of
//! cases of `fmi2_slave::harness::DEFAULT_CASES`; run more with
//! `FUZZ_SEED=<n> FUZZ_CASES=<n> cargo test --release -p fmu-counter --test system fuzz3:: -- --nocapture`.

//!
//! The cycle is set to its shortest, 1 ms, before each initialization, so that the random steps
//! (mostly 10 us, some 0.1 and 1 ms) reach the boundaries where the output clock `cycle_tick`
//! ticks: the harness then checks eventHandlingNeeded, the clock in Event Mode and the refusal
//! of a step before the event is handled.

#[test]
fn random_fmi3_calls_arguments_and_states_break_no_invariant() {
    let start = &[(fmu_counter::vr::CYCLE_TIME, fmu_counter::CYCLE_TIME_MIN)];
    let report =
        fmi3_slave::harness::check_with::<fmu_counter::Counter>("counter (cycle_counter)", start);
    assert!(
        report.output_ticks > 0 && report.ticks_handled > 0,
        "{report}"
    );
}
