//! The plant's integration tests in one test binary (the FMI layer and the model are compiled
//! once, not once per file): the physics against the paper's equations, Model Exchange, the
//! work bound of one doStep and the fuzz harness. Run one file's tests with its module name,
//! e.g. `cargo test --release -p fmu-plant --test system physics::`.

mod fuzz;
mod fuzz3;
mod model_exchange;
mod physics;
mod work_bound;
