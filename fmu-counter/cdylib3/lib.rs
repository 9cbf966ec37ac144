//! The cycle_counter FMU binary of FMI 3.0: the 75 functions of `fmi3Functions.h` for the counter model
//! (Co-Simulation; `fmu-pack build` packages it as `dist/fmi3/cycle_counter.fmu`, the file renamed to
//! `binaries/x86_64-linux/cycle_counter.so`). A crate of its own beside the FMI 2.0 binary
//! (`fmu-counter/cdylib`), so that the FMI 2.0 FMU's symbols and build are unchanged.
fmi3_slave::export_fmi3!(fmu_counter::Counter);
