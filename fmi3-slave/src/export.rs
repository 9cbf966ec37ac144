//! [`export_fmi3!`]: the `extern "C"` symbols of [`crate::ffi::EXPORTED`] for one model type,
//! each one line that calls [`crate::ffi`] (the signatures of `headers/fmi3FunctionTypes.h`,
//! FMI 3.0.2).

/// Export the FMI 3.0 Co-Simulation functions of [`crate::ffi::EXPORTED`] for one model type:
/// `fmi3_slave::export_fmi3!(my_crate::MyModel);` at module level. The symbols go into the
/// binary that expands it (no FMU of the project expands it yet).
#[macro_export]
macro_rules! export_fmi3 {
    ($model:ty) => {
        pub mod fmi3_exports {
            #![allow(non_snake_case, clippy::missing_safety_doc, clippy::too_many_arguments)]
            use super::*;
            use std::ffi::c_char;
            use $crate::ffi::{
                self, Fmi3Boolean, Fmi3Instance, Fmi3InstanceEnvironment, Fmi3IntermediateUpdate,
                Fmi3LogMessage, Fmi3Status, Fmi3String,
            };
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
                _name: Fmi3String,
                _token: Fmi3String,
                _resources: Fmi3String,
                _visible: Fmi3Boolean,
                logging_on: Fmi3Boolean,
                env: Fmi3InstanceEnvironment,
                log: Option<Fmi3LogMessage>,
            ) -> Fmi3Instance {
                ffi::instantiate_other::<M>(
                    "fmi3InstantiateModelExchange",
                    "Model Exchange",
                    logging_on,
                    env,
                    log,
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
        }
    };
}
