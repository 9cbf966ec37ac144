//! The FMI 3.0 state machines of Co-Simulation (FMI 3.0.2 §4.2) and Model Exchange (§3.2) with
//! their common states (§2.3): the states this layer can be in, and for every call one bit mask
//! of the states in which it is allowed per interface. [`crate::Instance`] checks the mask at
//! the top of every call and moves to [`State::Terminated`] when a call is refused with
//! fmi3Error ("If any function called in super state FMU State Settable returns fmi3Error, the
//! FMU enters state Terminated", `2_3_common_states.adoc:24`). `tests/state_machine.rs` checks
//! every mask against an independent copy of the standard's lists.
//!
//! Configuration, Reconfiguration, Intermediate Update and Clock Activation Mode are not
//! states of this layer: the project's FMUs have no structural parameters, no intermediate
//! update and no Scheduled Execution, so nothing enters them.

/// fmi3Status.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
#[repr(i32)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "fmi3OK",
            Status::Warning => "fmi3Warning",
            Status::Discard => "fmi3Discard",
            Status::Error => "fmi3Error",
            Status::Fatal => "fmi3Fatal",
        }
    }
}

/// A call that did not succeed: the status it returns. The reason has been logged by then
/// (if the logging settings let it through).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Refused {
    /// fmi3Discard: the FMU is in the same state as before the call (`2_2:209-214`).
    Discard,
    /// fmi3Error: an illegal call or argument; the instance is in [`State::Terminated`].
    Error,
}

impl Refused {
    pub fn status(self) -> Status {
        match self {
            Refused::Discard => Status::Discard,
            Refused::Error => Status::Error,
        }
    }
}

/// The result of an FMI 3.0 call in safe Rust.
pub type CallResult<T = ()> = std::result::Result<T, Refused>;

/// The interface an instance was instantiated for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interface {
    ModelExchange,
    CoSimulation,
}

impl Interface {
    pub fn name(self) -> &'static str {
        match self {
            Interface::ModelExchange => "Model Exchange",
            Interface::CoSimulation => "Co-Simulation",
        }
    }

    /// The states of this interface's state machine.
    pub const fn states(self) -> u8 {
        let common = mask(&[Instantiated, InitializationMode, EventMode, Terminated]);
        match self {
            Interface::ModelExchange => common | ContinuousTimeMode.bit(),
            Interface::CoSimulation => common | StepMode.bit(),
        }
    }

    pub fn has_state(self, state: State) -> bool {
        self.states() & state.bit() != 0
    }
}

/// The states of the layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum State {
    Instantiated,
    InitializationMode,
    EventMode,
    /// Co-Simulation only.
    StepMode,
    /// Model Exchange only.
    ContinuousTimeMode,
    Terminated,
}

use State::*;

impl State {
    pub const fn bit(self) -> u8 {
        1 << (self as u8)
    }

    pub fn name(self) -> &'static str {
        match self {
            Instantiated => "Instantiated",
            InitializationMode => "Initialization Mode",
            EventMode => "Event Mode",
            StepMode => "Step Mode",
            ContinuousTimeMode => "Continuous-Time Mode",
            Terminated => "Terminated",
        }
    }
}

const fn mask(states: &[State]) -> u8 {
    let mut m = 0;
    let mut i = 0;
    while i < states.len() {
        m |= states[i].bit();
        i += 1;
    }
    m
}

/// The FMI 3.0 functions, grouped where the standard allows them in the same states.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Call {
    SetDebugLogging,
    Reset,
    FreeInstance,
    /// fmi3GetFMUState, fmi3SetFMUState, fmi3FreeFMUState, fmi3SerializedFMUStateSize,
    /// fmi3SerializeFMUState, fmi3DeserializeFMUState.
    FmuState,
    EnterInitializationMode,
    EnterConfigurationMode,
    ExitConfigurationMode,
    GetNumberOfContinuousStates,
    GetNumberOfEventIndicators,
    /// fmi3Set{Float32, ..., Binary}.
    Set,
    /// fmi3Get{Float32, ..., Binary}.
    Get,
    ExitInitializationMode,
    GetContinuousStates,
    GetContinuousStateDerivatives,
    GetEventIndicators,
    GetNominalsOfContinuousStates,
    /// fmi3GetDirectionalDerivative, fmi3GetAdjointDerivative.
    GetDirectionalOrAdjointDerivative,
    /// fmi3GetShiftDecimal, fmi3GetShiftFraction.
    GetShift,
    /// fmi3GetIntervalDecimal, fmi3GetIntervalFraction.
    GetInterval,
    /// fmi3SetIntervalDecimal, fmi3SetIntervalFraction, fmi3SetShiftDecimal,
    /// fmi3SetShiftFraction.
    SetIntervalOrShift,
    Terminate,
    SetClock,
    GetClock,
    EvaluateDiscreteStates,
    UpdateDiscreteStates,
    EnterContinuousTimeMode,
    EnterStepMode,
    EnterEventMode,
    DoStep,
    GetOutputDerivatives,
    SetTime,
    SetContinuousStates,
    CompletedIntegratorStep,
    /// fmi3GetNumberOfVariableDependencies, fmi3GetVariableDependencies.
    GetVariableDependencies,
    /// Scheduled Execution.
    ActivateModelPartition,
}

impl Call {
    pub const ALL: &'static [Call] = &[
        Call::SetDebugLogging,
        Call::Reset,
        Call::FreeInstance,
        Call::FmuState,
        Call::EnterInitializationMode,
        Call::EnterConfigurationMode,
        Call::ExitConfigurationMode,
        Call::GetNumberOfContinuousStates,
        Call::GetNumberOfEventIndicators,
        Call::Set,
        Call::Get,
        Call::ExitInitializationMode,
        Call::GetContinuousStates,
        Call::GetContinuousStateDerivatives,
        Call::GetEventIndicators,
        Call::GetNominalsOfContinuousStates,
        Call::GetDirectionalOrAdjointDerivative,
        Call::GetShift,
        Call::GetInterval,
        Call::SetIntervalOrShift,
        Call::Terminate,
        Call::SetClock,
        Call::GetClock,
        Call::EvaluateDiscreteStates,
        Call::UpdateDiscreteStates,
        Call::EnterContinuousTimeMode,
        Call::EnterStepMode,
        Call::EnterEventMode,
        Call::DoStep,
        Call::GetOutputDerivatives,
        Call::SetTime,
        Call::SetContinuousStates,
        Call::CompletedIntegratorStep,
        Call::GetVariableDependencies,
        Call::ActivateModelPartition,
    ];

    /// The C function, or for a group its family (`fmi3Get{VariableType}`).
    pub fn name(self) -> &'static str {
        match self {
            Call::SetDebugLogging => "fmi3SetDebugLogging",
            Call::Reset => "fmi3Reset",
            Call::FreeInstance => "fmi3FreeInstance",
            Call::FmuState => "fmi3Get/Set/Free/Serialize/DeserializeFMUState",
            Call::EnterInitializationMode => "fmi3EnterInitializationMode",
            Call::EnterConfigurationMode => "fmi3EnterConfigurationMode",
            Call::ExitConfigurationMode => "fmi3ExitConfigurationMode",
            Call::GetNumberOfContinuousStates => "fmi3GetNumberOfContinuousStates",
            Call::GetNumberOfEventIndicators => "fmi3GetNumberOfEventIndicators",
            Call::Set => "fmi3Set{VariableType}",
            Call::Get => "fmi3Get{VariableType}",
            Call::ExitInitializationMode => "fmi3ExitInitializationMode",
            Call::GetContinuousStates => "fmi3GetContinuousStates",
            Call::GetContinuousStateDerivatives => "fmi3GetContinuousStateDerivatives",
            Call::GetEventIndicators => "fmi3GetEventIndicators",
            Call::GetNominalsOfContinuousStates => "fmi3GetNominalsOfContinuousStates",
            Call::GetDirectionalOrAdjointDerivative => {
                "fmi3GetDirectionalDerivative/fmi3GetAdjointDerivative"
            }
            Call::GetShift => "fmi3GetShift{Decimal,Fraction}",
            Call::GetInterval => "fmi3GetInterval{Decimal,Fraction}",
            Call::SetIntervalOrShift => "fmi3Set{Interval,Shift}{Decimal,Fraction}",
            Call::Terminate => "fmi3Terminate",
            Call::SetClock => "fmi3SetClock",
            Call::GetClock => "fmi3GetClock",
            Call::EvaluateDiscreteStates => "fmi3EvaluateDiscreteStates",
            Call::UpdateDiscreteStates => "fmi3UpdateDiscreteStates",
            Call::EnterContinuousTimeMode => "fmi3EnterContinuousTimeMode",
            Call::EnterStepMode => "fmi3EnterStepMode",
            Call::EnterEventMode => "fmi3EnterEventMode",
            Call::DoStep => "fmi3DoStep",
            Call::GetOutputDerivatives => "fmi3GetOutputDerivatives",
            Call::SetTime => "fmi3SetTime",
            Call::SetContinuousStates => "fmi3SetContinuousStates",
            Call::CompletedIntegratorStep => "fmi3CompletedIntegratorStep",
            Call::GetVariableDependencies => {
                "fmi3GetNumberOfVariableDependencies/fmi3GetVariableDependencies"
            }
            Call::ActivateModelPartition => "fmi3ActivateModelPartition",
        }
    }

    /// Whether the interface has this function (the ones of Model Exchange only, of
    /// Co-Simulation only, of Scheduled Execution only, and the common ones).
    pub fn belongs_to(self, interface: Interface) -> bool {
        use Call::*;
        match self {
            GetNumberOfContinuousStates
            | GetNumberOfEventIndicators
            | GetContinuousStates
            | GetContinuousStateDerivatives
            | GetEventIndicators
            | GetNominalsOfContinuousStates
            | EnterContinuousTimeMode
            | SetTime
            | SetContinuousStates
            | CompletedIntegratorStep => interface == Interface::ModelExchange,
            EnterStepMode | DoStep | GetOutputDerivatives => interface == Interface::CoSimulation,
            ActivateModelPartition => false,
            _ => true,
        }
    }

    /// The states of `interface` in which the call is allowed (0 if it is not a function of
    /// the interface). Conditions on a cell (which variables a setter may set in which state,
    /// fmi3EnterEventMode only with eventModeUsed, the clocks a clock function applies to) are
    /// checked by the call.
    pub const fn allowed(self, interface: Interface) -> u8 {
        let cs = matches!(interface, Interface::CoSimulation);
        // The super state FMU State Settable: every state (2_3:20-203).
        let settable = interface.states();
        let m = match self {
            Call::SetDebugLogging | Call::Reset | Call::FreeInstance | Call::FmuState => settable,
            Call::EnterInitializationMode => Instantiated.bit(),
            Call::EnterConfigurationMode => {
                if cs {
                    mask(&[Instantiated, StepMode])
                } else {
                    mask(&[Instantiated, EventMode])
                }
            }
            Call::ExitConfigurationMode => 0,
            Call::GetNumberOfContinuousStates | Call::GetNumberOfEventIndicators => {
                mask(&[Instantiated, EventMode])
            }
            Call::Set => mask(&[
                Instantiated,
                InitializationMode,
                EventMode,
                StepMode,
                ContinuousTimeMode,
            ]),
            Call::Get | Call::GetDirectionalOrAdjointDerivative => mask(&[
                InitializationMode,
                EventMode,
                StepMode,
                ContinuousTimeMode,
                Terminated,
            ]),
            Call::ExitInitializationMode => InitializationMode.bit(),
            Call::GetContinuousStates
            | Call::GetContinuousStateDerivatives
            | Call::GetEventIndicators
            | Call::GetNominalsOfContinuousStates => mask(&[
                InitializationMode,
                EventMode,
                ContinuousTimeMode,
                Terminated,
            ]),
            Call::GetShift | Call::SetIntervalOrShift => InitializationMode.bit(),
            Call::GetInterval => mask(&[InitializationMode, EventMode]),
            Call::Terminate => mask(&[EventMode, StepMode, ContinuousTimeMode]),
            Call::SetClock
            | Call::GetClock
            | Call::EvaluateDiscreteStates
            | Call::UpdateDiscreteStates
            | Call::EnterContinuousTimeMode
            | Call::EnterStepMode => EventMode.bit(),
            Call::EnterEventMode => mask(&[StepMode, ContinuousTimeMode]),
            Call::DoStep => StepMode.bit(),
            Call::GetOutputDerivatives => mask(&[StepMode, Terminated]),
            Call::SetTime | Call::SetContinuousStates | Call::CompletedIntegratorStep => {
                ContinuousTimeMode.bit()
            }
            Call::GetVariableDependencies | Call::ActivateModelPartition => 0,
        };
        m & interface.states()
    }

    /// Allowed in `state` of an instance of `interface`: the function belongs to the interface
    /// and its mask has the state.
    pub fn allowed_in(self, interface: Interface, state: State) -> bool {
        self.belongs_to(interface) && self.allowed(interface) & state.bit() != 0
    }
}
