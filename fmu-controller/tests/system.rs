//! The controller's integration tests, in one test binary (the loop's generic code is built
//! once, not once per file): the closed-form error dynamics, the co-simulation against the
//! monolithic reference, the learning through the FMU, the learners, the safeguard, the
//! held-input couplings, the output derivatives, the FMU state and the fuzz harness. Run one
//! file's tests with its module name, e.g.
//! `cargo test --release -p fmu-controller --test system safeguard::`.

mod clock3;
mod common;
mod convergence;
mod cosim_vs_monolithic;
mod error_dynamics;
mod fmu_state;
mod fuzz;
mod fuzz3;
mod held;
mod learners;
mod learning;
mod me_loop;
mod model_exchange;
mod output_derivatives;
mod prediction_cost;
mod ranges;
mod restored_derivatives;
mod safeguard;
mod step_size;
