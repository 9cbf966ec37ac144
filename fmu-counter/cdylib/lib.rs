//! The cycle_counter FMU binary: the FMI 2.0 Co-Simulation functions for the cycle counter.
fmi2_slave::export_fmi2!(fmu_counter::Counter);
