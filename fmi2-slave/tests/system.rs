//! The layer's integration tests in one test binary (the test models and the layer are compiled
//! once, not once per file): the C ABI, the modelDescription, Model Exchange, output ranges,
//! the state machines and untrusted FMU states. `call_log.rs` is a binary of its own: it sets
//! the environment variable every instance reads at fmi2Instantiate. Run one file's tests with
//! its module name, e.g. `cargo test --release -p fmi2-slave --test system state_machine::`.

mod c_abi;
mod common;
mod model_description;
mod model_exchange;
mod output_ranges;
mod state_machine;
mod untrusted_states;
