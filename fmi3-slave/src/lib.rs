//! `fmi3-slave`: the FMI 3.0 layer of the project's FMUs, beside `fmi2-slave` and over the same
//! [`fmi2_slave::Model`] trait and variable table (the decision of docs/fmi3.md). What exists:
//! the state machines ([`state`]), a Co-Simulation instance in safe Rust ([`instance`]), FMU
//! states and the checks of a serialized one ([`fmu_state`]), the C functions of Co-Simulation
//! over it ([`ffi`], exported by [`export_fmi3!`]; the list in [`ffi::EXPORTED`]), the FMI
//! 3.0 modelDescription.xml generated from the table ([`xml`]), the standard's state table
//! written independently of [`state`] ([`standard`]), and the fuzz harness over the C ABI
//! ([`harness`]). The FMUs' binaries are the
//! `fmu-*/cdylib3` crates; `fmu-pack build` packages them as `dist/fmi3/<id>.fmu`.

pub mod export;
pub mod ffi;
pub mod fmu_state;
pub mod harness;
pub mod instance;
pub mod me;
pub mod standard;
pub mod state;
pub mod xml;

pub use instance::{
    instantiation_token, DiscreteStates, Instance, LogSink, StepOutcome, LOG_CATEGORIES,
};
pub use state::{Call, CallResult, Interface, Refused, State, Status};
