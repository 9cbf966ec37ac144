//! [`export_fmi3!`]: the 75 `extern "C"` symbols of [`crate::ffi::EXPORTED`] for one model
//! type, each one line that calls [`crate::ffi`] (the signatures of
//! `headers/fmi3FunctionTypes.h`, FMI 3.0.2). Boilerplate by nature.

/// Export the 75 FMI 3.0 functions of [`crate::ffi::EXPORTED`] for one model type:
/// `fmi3_slave::export_fmi3!(my_crate::MyModel);` at module level. The symbols go into the
/// binary that expands it (no FMU of the project expands it yet).
#[macro_export]
macro_rules! export_fmi3 {
    ($model:ty) => {
        pub mod fmi3_exports {
            #![allow(non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]
            use super::*;
            use std::ffi::{c_char, c_int, c_void};
            use $crate::ffi::{
                self, Fmi3Boolean, Fmi3Instance, Fmi3InstanceEnvironment, Fmi3IntermediateUpdate,
                Fmi3LogMessage, Fmi3Status, Fmi3String,
            };
            use $crate::state::Call;
            type M = $model;
            type Vr = u32;

            #[no_mangle]
            pub extern "C" fn fmi3GetVersion() -> *const c_char {
                ffi::get_version()
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetDebugLogging(
                c: Fmi3Instance,
                on: Fmi3Boolean,
                n: usize,
                cats: *const Fmi3String,
            ) -> Fmi3Status {
                ffi::set_debug_logging::<M>(c, on, n, cats)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateModelExchange(
                name: Fmi3String,
                token: Fmi3String,
                resources: Fmi3String,
                visible: Fmi3Boolean,
                logging_on: Fmi3Boolean,
                env: Fmi3InstanceEnvironment,
                log: Option<Fmi3LogMessage>,
            ) -> Fmi3Instance {
                ffi::instantiate_model_exchange::<M>(
                    name, token, resources, visible, logging_on, env, log,
                )
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
                name: Fmi3String,
                token: Fmi3String,
                resources: Fmi3String,
                visible: Fmi3Boolean,
                logging_on: Fmi3Boolean,
                event_mode_used: Fmi3Boolean,
                early_return_allowed: Fmi3Boolean,
                required: *const Vr,
                n_required: usize,
                env: Fmi3InstanceEnvironment,
                log: Option<Fmi3LogMessage>,
                intermediate: Option<Fmi3IntermediateUpdate>,
            ) -> Fmi3Instance {
                ffi::instantiate_co_simulation::<M>(
                    name,
                    token,
                    resources,
                    visible,
                    logging_on,
                    event_mode_used,
                    early_return_allowed,
                    required,
                    n_required,
                    env,
                    log,
                    intermediate,
                )
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
                _name: Fmi3String,
                _token: Fmi3String,
                _resources: Fmi3String,
                _visible: Fmi3Boolean,
                logging_on: Fmi3Boolean,
                env: Fmi3InstanceEnvironment,
                log: Option<Fmi3LogMessage>,
                _clock_update: Option<unsafe extern "C" fn(Fmi3InstanceEnvironment)>,
                _lock: Option<unsafe extern "C" fn()>,
                _unlock: Option<unsafe extern "C" fn()>,
            ) -> Fmi3Instance {
                ffi::instantiate_other::<M>(
                    "fmi3InstantiateScheduledExecution",
                    "Scheduled Execution",
                    logging_on,
                    env,
                    log,
                )
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeInstance(c: Fmi3Instance) {
                ffi::free_instance::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterInitializationMode(
                c: Fmi3Instance,
                tol_def: Fmi3Boolean,
                tol: f64,
                start: f64,
                stop_def: Fmi3Boolean,
                stop: f64,
            ) -> Fmi3Status {
                ffi::enter_initialization_mode::<M>(c, tol_def, tol, start, stop_def, stop)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ExitInitializationMode(c: Fmi3Instance) -> Fmi3Status {
                ffi::exit_initialization_mode::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterEventMode(c: Fmi3Instance) -> Fmi3Status {
                ffi::enter_event_mode::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3Terminate(c: Fmi3Instance) -> Fmi3Status {
                ffi::terminate::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3Reset(c: Fmi3Instance) -> Fmi3Status {
                ffi::reset::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFloat64(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *mut f64,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::get_float64::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt32(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *mut i32,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::get_int32::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetBoolean(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *mut Fmi3Boolean,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::get_boolean::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetString(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *mut Fmi3String,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::get_string::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetClock(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *mut Fmi3Boolean,
            ) -> Fmi3Status {
                ffi::get_clock::<M>(c, vrs, n_vrs, values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFloat64(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *const f64,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::set_float64::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt32(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *const i32,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::set_int32::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetBoolean(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *const Fmi3Boolean,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::set_boolean::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetString(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *const Fmi3String,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::set_string::<M>(c, vrs, n_vrs, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetClock(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                values: *const Fmi3Boolean,
            ) -> Fmi3Status {
                ffi::set_clock::<M>(c, vrs, n_vrs, values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
                c: Fmi3Instance,
                discrete_states_need_update: *mut Fmi3Boolean,
                terminate_simulation: *mut Fmi3Boolean,
                nominals_changed: *mut Fmi3Boolean,
                values_changed: *mut Fmi3Boolean,
                next_event_time_defined: *mut Fmi3Boolean,
                next_event_time: *mut f64,
            ) -> Fmi3Status {
                ffi::update_discrete_states::<M>(
                    c,
                    discrete_states_need_update,
                    terminate_simulation,
                    nominals_changed,
                    values_changed,
                    next_event_time_defined,
                    next_event_time,
                )
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterStepMode(c: Fmi3Instance) -> Fmi3Status {
                ffi::enter_step_mode::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetOutputDerivatives(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                orders: *const i32,
                values: *mut f64,
                n_values: usize,
            ) -> Fmi3Status {
                ffi::get_output_derivatives::<M>(c, vrs, n_vrs, orders, values, n_values)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DoStep(
                c: Fmi3Instance,
                tc: f64,
                h: f64,
                no_set_prior: Fmi3Boolean,
                event_handling_needed: *mut Fmi3Boolean,
                terminate_simulation: *mut Fmi3Boolean,
                early_return: *mut Fmi3Boolean,
                last_successful_time: *mut f64,
            ) -> Fmi3Status {
                ffi::do_step::<M>(
                    c,
                    tc,
                    h,
                    no_set_prior,
                    event_handling_needed,
                    terminate_simulation,
                    early_return,
                    last_successful_time,
                )
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFloat32(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut f32,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetFloat32", "Float32", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFloat32(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const f32,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetFloat32", "Float32", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt8(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut i8,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetInt8", "Int8", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt8(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const i8,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetInt8", "Int8", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetUInt8(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut u8,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetUInt8", "UInt8", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetUInt8(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const u8,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetUInt8", "UInt8", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt16(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut i16,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetInt16", "Int16", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt16(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const i16,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetInt16", "Int16", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetUInt16(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut u16,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetUInt16", "UInt16", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetUInt16(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const u16,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetUInt16", "UInt16", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetUInt32(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut u32,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetUInt32", "UInt32", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetUInt32(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const u32,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetUInt32", "UInt32", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetInt64(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut i64,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetInt64", "Int64", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetInt64(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const i64,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetInt64", "Int64", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetUInt64(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *mut u64,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetUInt64", "UInt64", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetUInt64(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _values: *const u64,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetUInt64", "UInt64", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetBinary(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _sizes: *mut usize,
                _values: *mut *const u8,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3GetBinary", "Binary", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetBinary(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _sizes: *const usize,
                _values: *const *const u8,
                _n_values: usize,
            ) -> Fmi3Status {
                ffi::wrong_type::<M>(c, "fmi3SetBinary", "Binary", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(
                c: Fmi3Instance,
                _vr: Vr,
                _n: *mut usize,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::GetVariableDependencies, "fmi3GetNumberOfVariableDependencies", "this FMU does not provide per-element dependencies (providesPerElementDependencies = false): the dependencies are in its modelDescription.xml")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetVariableDependencies(
                c: Fmi3Instance,
                _dependent: Vr,
                _element_indices_of_dependent: *mut usize,
                _independents: *mut Vr,
                _element_indices_of_independents: *mut usize,
                _kinds: *mut c_int,
                _n: usize,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::GetVariableDependencies, "fmi3GetVariableDependencies", "this FMU does not provide per-element dependencies (providesPerElementDependencies = false): the dependencies are in its modelDescription.xml")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetFMUState(
                c: Fmi3Instance,
                state: *mut *mut c_void,
            ) -> Fmi3Status {
                ffi::get_fmu_state::<M>(c, state)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetFMUState(
                c: Fmi3Instance,
                state: *mut c_void,
            ) -> Fmi3Status {
                ffi::set_fmu_state::<M>(c, state)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3FreeFMUState(
                c: Fmi3Instance,
                state: *mut *mut c_void,
            ) -> Fmi3Status {
                ffi::free_fmu_state::<M>(c, state)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
                c: Fmi3Instance,
                state: *mut c_void,
                size: *mut usize,
            ) -> Fmi3Status {
                ffi::serialized_fmu_state_size::<M>(c, state, size)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SerializeFMUState(
                c: Fmi3Instance,
                state: *mut c_void,
                bytes: *mut u8,
                size: usize,
            ) -> Fmi3Status {
                ffi::serialize_fmu_state::<M>(c, state, bytes, size)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3DeserializeFMUState(
                c: Fmi3Instance,
                bytes: *const u8,
                size: usize,
                state: *mut *mut c_void,
            ) -> Fmi3Status {
                ffi::deserialize_fmu_state::<M>(c, bytes, size, state)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetDirectionalDerivative(
                c: Fmi3Instance,
                _unknowns: *const Vr,
                _n_unknowns: usize,
                _knowns: *const Vr,
                _n_knowns: usize,
                _seed: *const f64,
                _n_seed: usize,
                _sensitivity: *mut f64,
                _n_sensitivity: usize,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::GetDirectionalOrAdjointDerivative, "fmi3GetDirectionalDerivative", "this FMU does not provide directional or adjoint derivatives (providesDirectionalDerivatives = false, providesAdjointDerivatives = false)")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetAdjointDerivative(
                c: Fmi3Instance,
                _unknowns: *const Vr,
                _n_unknowns: usize,
                _knowns: *const Vr,
                _n_knowns: usize,
                _seed: *const f64,
                _n_seed: usize,
                _sensitivity: *mut f64,
                _n_sensitivity: usize,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::GetDirectionalOrAdjointDerivative, "fmi3GetAdjointDerivative", "this FMU does not provide directional or adjoint derivatives (providesDirectionalDerivatives = false, providesAdjointDerivatives = false)")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterConfigurationMode(
                c: Fmi3Instance,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::EnterConfigurationMode, "fmi3EnterConfigurationMode", "this FMU has no structural parameters, so Configuration Mode must not be entered (2_3_common_states.adoc:690)")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ExitConfigurationMode(
                c: Fmi3Instance,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::ExitConfigurationMode, "fmi3ExitConfigurationMode", "this FMU is never in Configuration or Reconfiguration Mode (it has no structural parameters)")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetIntervalDecimal(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _intervals: *mut f64,
                _qualifiers: *mut c_int,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::GetInterval, "fmi3GetIntervalDecimal", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetIntervalFraction(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _counters: *mut u64,
                _resolutions: *mut u64,
                _qualifiers: *mut c_int,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::GetInterval, "fmi3GetIntervalFraction", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetShiftDecimal(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _shifts: *mut f64,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::GetShift, "fmi3GetShiftDecimal", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetShiftFraction(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _counters: *mut u64,
                _resolutions: *mut u64,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::GetShift, "fmi3GetShiftFraction", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetIntervalDecimal(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _intervals: *const f64,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::SetIntervalOrShift, "fmi3SetIntervalDecimal", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetIntervalFraction(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _counters: *const u64,
                _resolutions: *const u64,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::SetIntervalOrShift, "fmi3SetIntervalFraction", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetShiftDecimal(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _shifts: *const f64,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::SetIntervalOrShift, "fmi3SetShiftDecimal", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetShiftFraction(
                c: Fmi3Instance,
                vrs: *const Vr,
                n_vrs: usize,
                _counters: *const u64,
                _resolutions: *const u64,
            ) -> Fmi3Status {
                ffi::clock_timing::<M>(c, Call::SetIntervalOrShift, "fmi3SetShiftFraction", vrs, n_vrs)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(
                c: Fmi3Instance,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::EvaluateDiscreteStates, "fmi3EvaluateDiscreteStates", "this FMU does not provide it (providesEvaluateDiscreteStates = false); fmi3UpdateDiscreteStates evaluates the event")
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(
                c: Fmi3Instance,
            ) -> Fmi3Status {
                ffi::enter_continuous_time_mode::<M>(c)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
                c: Fmi3Instance,
                no_set_prior: Fmi3Boolean,
                enter_event_mode: *mut Fmi3Boolean,
                terminate: *mut Fmi3Boolean,
            ) -> Fmi3Status {
                ffi::completed_integrator_step::<M>(c, no_set_prior, enter_event_mode, terminate)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetTime(
                c: Fmi3Instance,
                time: f64,
            ) -> Fmi3Status {
                ffi::set_time::<M>(c, time)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3SetContinuousStates(
                c: Fmi3Instance,
                x: *const f64,
                n: usize,
            ) -> Fmi3Status {
                ffi::set_continuous_states::<M>(c, x, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
                c: Fmi3Instance,
                dx: *mut f64,
                n: usize,
            ) -> Fmi3Status {
                ffi::get_continuous_state_derivatives::<M>(c, dx, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetEventIndicators(
                c: Fmi3Instance,
                z: *mut f64,
                n: usize,
            ) -> Fmi3Status {
                ffi::get_event_indicators::<M>(c, z, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetContinuousStates(
                c: Fmi3Instance,
                x: *mut f64,
                n: usize,
            ) -> Fmi3Status {
                ffi::get_continuous_states::<M>(c, x, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
                c: Fmi3Instance,
                nominals: *mut f64,
                n: usize,
            ) -> Fmi3Status {
                ffi::get_nominals_of_continuous_states::<M>(c, nominals, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(
                c: Fmi3Instance,
                n: *mut usize,
            ) -> Fmi3Status {
                ffi::get_number_of::<M>(c, Call::GetNumberOfEventIndicators, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(
                c: Fmi3Instance,
                n: *mut usize,
            ) -> Fmi3Status {
                ffi::get_number_of::<M>(c, Call::GetNumberOfContinuousStates, n)
            }
            #[no_mangle]
            pub unsafe extern "C" fn fmi3ActivateModelPartition(
                c: Fmi3Instance,
                _clock: Vr,
                _activation_time: f64,
            ) -> Fmi3Status {
                ffi::refuse::<M>(c, Call::ActivateModelPartition, "fmi3ActivateModelPartition", "a function of Scheduled Execution, which this FMU does not offer")
            }
        }
    };
}
