//! The native master: the project's loop ([`cosim::Loop`]) through the FMUs' C ABI, in Rust.
//!
//! FMI 2.0 FMUs are imported (extracted, their modelDescription parsed, their binaries loaded)
//! by the `fmi` crate ([`library`]); the instances are driven through its raw binding
//! ([`imported`]), which implements [`cosim::Slave`]. FMI 3.0 Co-Simulation FMUs are imported
//! by this master itself ([`library3`]: the `zip` crate, the modelDescription read by [`md3`]
//! with `xmlparser`, the binary loaded through `fmi-sys`'s raw fmi3 binding) and driven by
//! [`imported3`], the other [`cosim::Slave`]; the variable table and the messages are shared. On the same scenario this master makes
//! the same calls in the same order with the same time values as the fmpy master, so their
//! results are bit-identical; the output files are the same bytes ([`output`]).
//!
//! - [`messages`]: the FMUs' log messages, captured per instance for the errors.
//! - [`run`]: a whole run with the recorder and the timing.
//! - [`branch`]: warm up once, save the FMU states, run variants from there.

pub mod branch;
pub mod imported;
pub mod imported3;
pub mod library;
pub mod library3;
pub mod md3;
pub mod messages;
pub mod output;
pub mod run;

pub use branch::{branch_loaded, BranchOutput, Variant};
pub use imported::{Imported, StateId};
pub use imported3::Imported3;
pub use library::{Described, FmuLib, Var, Variables};
pub use library3::{fmi_version, Fmu3Lib};
pub use messages::{echo_fmu_messages, install_logger};
pub use output::{write, FmuInfo};
pub use run::{
    check_fmi, check_version, default_fmus, default_fmus_of, initialize, initialize3,
    initialize_me, progress_bar, run, run3_loaded, run_loaded, run_me_loaded, vm_hwm_kib, MeReport,
    Native3Loop, NativeLoop, NativeMeLoop, Options, RunOutput, Timing,
};
