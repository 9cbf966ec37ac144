//! `fmi2-slave`: the FMI 2.0 layer shared by the project's FMUs: Co-Simulation for every FMU,
//! Model Exchange for the models that declare it ([`Model::MODEL_EXCHANGE`]).
//!
//! An FMU is a [`Model`]: a [`ModelInfo`] (identity, capabilities and the variable table) plus
//! its equations. This crate supplies everything FMI: the 34 C functions ([`export_fmi2!`]),
//! the state machine checked at the top of every call, the value store with its causality
//! rules, input extrapolation from fmi2SetRealInputDerivatives, FMU state snapshots and their
//! serialization, logging through the callback, and the modelDescription.xml generated from
//! the same variable table the binary serves.

pub mod clock;
pub mod export;
pub mod ffi;
pub mod fmu_state;
pub mod harness;
pub mod instance;
pub mod log;
pub mod me;
pub mod model;
pub mod registry;
pub mod state;
pub mod status;
pub mod table;
pub mod units;
pub mod variables;
pub mod xml;

pub use clock::Clock;
pub use instance::{Instance, LogSink, Snapshot};
pub use model::{
    Capabilities, DefaultExperiment, EventInfo, EventLog, InputPolynomial, Model, ModelExchange,
    ModelInfo, StepError, Values,
};
pub use state::{Call, CallResult, Interface, Refused, State, Status, StatusKind};
pub use variables::{Causality, Dependencies, Initial, Start, VarType, Variability, Variable, Vr};

/// A number for a message, in short form: up to 6 significant digits, exponent form outside
/// [1e-4, 1e6) (`1e300` stays `1e300`, not 301 digits).
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let x = self.0;
        if !x.is_finite() || x == 0.0 {
            return write!(f, "{x}");
        }
        let a = x.abs();
        if (1e-4..1e6).contains(&a) {
            let s = format!("{:.*}", (5 - a.log10().floor() as i32).max(0) as usize, x);
            let s = if s.contains('.') {
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                s
            };
            f.write_str(&s)
        } else {
            let s = format!("{x:.5e}");
            let (m, e) = s.split_once('e').unwrap_or((&s, "0"));
            let m = if m.contains('.') {
                m.trim_end_matches('0').trim_end_matches('.')
            } else {
                m
            };
            write!(f, "{m}e{e}")
        }
    }
}

#[cfg(test)]
mod num_tests {
    use super::Num;

    #[test]
    fn numbers_in_messages_are_short() {
        for (x, s) in [
            (1e300, "1e300"),
            (1e-12, "1e-12"),
            (5e-5, "5e-5"),
            (0.1 + 0.2, "0.3"),
            (123456.7, "123457"),
            (1.5, "1.5"),
            (-2.0, "-2"),
            (0.0, "0"),
            (f64::INFINITY, "inf"),
            (1.0e6, "1e6"),
            (-3.14159265e-7, "-3.14159e-7"),
        ] {
            assert_eq!(Num(x).to_string(), s, "{x:e}");
        }
    }
}
