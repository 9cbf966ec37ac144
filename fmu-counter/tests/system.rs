//! The counter's integration tests in one test binary: its timing under the engines' clocks and
//! the fuzz harness. Run one file's tests with its module name, e.g.
//! `cargo test --release -p fmu-counter --test system timing::`.

mod fuzz;
mod fuzz3;
mod timing;
