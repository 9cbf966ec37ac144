//! The FMI 3.0 layer's integration tests in one test binary: the state machines against the
//! standard's lists, the plant through the Co-Simulation instance, the C ABI, FMU states and the
//! modelDescription. Run one file's tests with its module name, e.g.
//! `cargo test --release -p fmi3-slave --test system state_machine::`.

mod c_abi;
mod counter_cs;
mod fmu_state;
mod messages;
mod model_description;
mod plant_cs;
mod plant_me;
mod state_machine;
