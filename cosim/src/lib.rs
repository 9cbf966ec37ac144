//! The co-simulation loop of the project's Rust masters, written once.
//!
//! - [`scenario`]: the scenario files that drive every master (and the fmpy one).
//! - [`slave`]: what the loop needs of an FMU instance ([`Slave`]), the errors it reports, and
//!   the implementation for the FMI layer's safe `Instance` ([`Safe`]).
//! - [`bare`]: the benchmark's floor, a model driven without the FMI layer.
//! - [`coupled`]: the loop ([`Loop`]) with its [`Hooks`].
//! - [`me`]: the Model Exchange loop ([`MeLoop`]): both FMUs' states integrated by one
//!   error-controlled solver, the cycle end a time event, what it needs of an instance
//!   ([`MeSlave`]).
//! - [`records`]: the rows the masters write (`cycles.csv`, `trace.csv`) and the hook that
//!   records them.
//!
//! The native master implements [`Slave`] for instances of the FMUs' shared libraries; the
//! Rust tests and the benchmark drive the same loop through [`Safe`] and [`bare::Bare`].

pub mod bare;
pub mod coupled;
pub mod me;
pub mod records;
pub mod scenario;
pub mod slave;

pub use coupled::{steps_per_cycle, Clock, ClockPath, Coupling, Hooks, Loop, NoHooks, Signals};
pub use me::{MeLoop, MeOptions, MeSlave, MeStats};
pub use records::{fmt_g, py_repr, CycleRow, Recorder, TraceRow};
pub use scenario::{Scenario, Value};
pub use slave::{Error, Group, Log, Messages, Result, Safe, Silent, Slave};

/// The plant outputs the controller measures (plant → controller, same names on both).
pub const MEASURED: [&str; 4] = ["x", "v", "acc", "i"];
/// The coil voltage (controller → plant).
pub const U: &str = "u";
/// The cycle counter input of both FMUs.
pub const CYCLE: &str = "cycle";
/// The plant's FMI 3.0 input clock of the cycle boundary (the reset a new `cycle` also does).
pub const CYCLE_RESET: &str = "cycle_reset";
/// The cycle counter's FMI 3.0 output clock, ticking at the end of the step that ends a cycle.
pub const CYCLE_TICK: &str = "cycle_tick";
/// The controller parameter that sets the cycle length.
pub const CYCLE_TIME: &str = "cycle_time";
/// The controller parameter that says what the master does with u.
pub const COUPLING: &str = "coupling";
