//! The mes_controller FMU binary: the 34 FMI 2.0 Co-Simulation functions for the controller.
fmi2_slave::export_fmi2!(fmu_controller::Controller);
