//! The em_actuator FMU binary: the 34 FMI 2.0 Co-Simulation functions for the plant model.
//! Kept apart from the model crate so that the model can be linked into other crates
//! (the controller's monolithic reference, the tools) without exporting FMI symbols.
fmi2_slave::export_fmi2!(fmu_plant::Plant);
