//! `fmi2-slave`: the FMI 2.0 Co-Simulation layer shared by the project's FMUs.
//!
//! An FMU is a [`Model`]: a [`ModelInfo`] (identity, capabilities and the variable table) plus
//! its equations. This crate supplies everything FMI: the 34 C functions ([`export_fmi2!`]),
//! the state machine checked at the top of every call, the value store with its causality
//! rules, input extrapolation from fmi2SetRealInputDerivatives, FMU state snapshots and their
//! serialization, logging through the callback, and the modelDescription.xml generated from
//! the same variable table the binary serves.

pub mod export;
pub mod ffi;
pub mod fmu_state;
pub mod instance;
pub mod model;
pub mod state;
pub mod status;
pub mod table;
pub mod units;
pub mod variables;
pub mod xml;

pub use instance::{Instance, LogSink, Snapshot};
pub use model::{
    Capabilities, DefaultExperiment, EventLog, InputPolynomial, Model, ModelInfo, StepError, Values,
};
pub use state::{Call, CallResult, Refused, State, Status, StatusKind};
pub use variables::{Causality, Dependencies, Initial, Start, VarType, Variability, Variable, Vr};
