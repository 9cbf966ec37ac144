//! The native master: the project's loop ([`cosim::Loop`]) through the FMUs' C ABI, in Rust.
//!
//! The FMUs are imported (extracted, their modelDescription parsed, their binaries loaded) by
//! the `fmi` crate ([`library`]); the instances are driven through its raw binding
//! ([`imported`]), which implements [`cosim::Slave`]. On the same scenario this master makes
//! the same calls in the same order with the same time values as the fmpy master, so their
//! results are bit-identical; the output files are the same bytes ([`output`]).
//!
//! - [`messages`]: the FMUs' log messages, captured per instance for the errors.
//! - [`run`]: a whole run with the recorder and the timing.
//! - [`branch`]: warm up once, save the FMU states, run variants from there.

pub mod branch;
pub mod imported;
pub mod library;
pub mod messages;
pub mod output;
pub mod run;

pub use branch::{branch_loaded, BranchOutput, Variant};
pub use imported::{Imported, StateId};
pub use library::{FmuLib, Var};
pub use messages::{echo_fmu_messages, install_logger};
pub use output::{write, FmuInfo};
pub use run::{
    default_fmus, initialize, initialize_me, progress_bar, run, run_loaded, run_me_loaded,
    vm_hwm_kib, MeReport, NativeLoop, NativeMeLoop, Options, RunOutput, Timing,
};
