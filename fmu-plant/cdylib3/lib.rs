//! The em_actuator FMU binary of FMI 3.0: the 75 functions of `fmi3Functions.h` for the plant
//! model (Co-Simulation; `fmu-pack build` packages it as `dist/fmi3/em_actuator.fmu`, the file
//! renamed to `binaries/x86_64-linux/em_actuator.so`). A crate of its own beside the FMI 2.0
//! binary (`fmu-plant/cdylib`), so that the FMI 2.0 FMU's symbols and build are unchanged.
fmi3_slave::export_fmi3!(fmu_plant::Plant);
