//! The learning controller FMU (`mes_controller`): the robust input-output linearizing
//! controller of Theorem 1 (eq. `example_u`) whose gains are auto-tuned once per cycle by
//! multi-parametric extremum seeking (Theorem 2, eqs. `partial_para_estimat`, `gains_update`)
//! or by the learners 2 and 3.
//!
//! The control laws are plain Rust modules (no FMI). From the leaves up (each module imports
//! only modules listed before it):
//!
//! - [`refusal`], [`reference`], [`cost`], [`gains`]: the reasons for refusing gains, the
//!   reference trajectory, the cycle cost, the gains with Ã, the Hurwitz test and P;
//! - [`law`]: the nominal model and eq. `example_u`; [`closed_loop`]: the law along the nominal
//!   closed loop (output derivatives); [`held`]: the law for masters that hold u;
//!   [`continuous`]: plant and law as one ODE;
//! - [`learners`]: the learning laws in one shape; [`safeguard`]: what is applied of their
//!   candidates; [`settings`]: parameter values decoded into typed settings;
//!   [`learner`]: the cycle bookkeeping; [`monolithic`]: the continuous-time reference;
//! - the FMU: its variable table ([`variables`]), documentation ([`documentation`]) and the
//!   glue of one communication step ([`controller`], its pieces in [`step`]) with its outputs ([`outputs`]), what it
//!   tells of the master and the loop ([`diagnosis`]) and the checks of a restored state
//!   ([`restore`]); the same FMU as Model Exchange ([`model_exchange`]).

// `!(x > 0.0)` and `!(q <= bound)` are how a NaN is refused along with the values out of range
// (every comparison with a NaN is false); `partial_cmp` would hide that.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod closed_loop;
pub mod continuous;
pub mod controller;
pub mod cost;
pub mod coupling;
pub mod diagnosis;
pub mod documentation;
pub mod gains;
pub mod held;
pub mod law;
pub mod learner;
pub mod learners;
pub mod model_exchange;
pub mod monolithic;
pub mod outputs;
pub mod reference;
pub mod refusal;
pub mod restore;
pub mod safeguard;
pub mod settings;
pub mod step;
pub mod variables;

use fmi2_slave::Values;

pub use controller::Controller;
pub use settings::Settings;
pub use variables::{vr, Parameters, VARIABLES};

/// The settings of a run from the controller's parameter values (see [`Settings`]).
pub fn settings_from(values: &Values) -> Result<Settings, String> {
    Settings::from_values(values).map_err(|e| e.to_string())
}
