//! The FMI 3.0 state machine, written independently of [`crate::state`] from the
//! "Allowed Function Calls" lists of the standard's text at tag v3.0.2
//! (github.com/modelica/fmi-standard, `docs/*.adoc`; each row cites file:line). Every call
//! is compared in every state of Co-Simulation and of Model Exchange with the masks of
//! [`crate::state`] by `tests/state_machine.rs`, and the fuzz harness ([`crate::harness`])
//! checks every call it makes against it. It lives in the library (not in a test) so that
//! both read the same copy; the instances never read it (they follow [`crate::state`]).
//!
//! The states are those the layer can be in: Instantiated, Initialization Mode, Event Mode,
//! Step Mode (Co-Simulation), Continuous-Time Mode (Model Exchange) and Terminated.
//! Configuration, Reconfiguration, Intermediate Update and Clock Activation Mode are never
//! entered (no structural parameters, no intermediate update, no Scheduled Execution), so
//! the calls allowed only there (fmi3ExitConfigurationMode) are allowed in none of ours.
//!
//! Abbreviations in the citations: `2_3` is `2_3_common_states.adoc`, `3_2`
//! `3_2_model_exchange_api.adoc`, `4_2` `4_2_co-simulation_api.adoc`, `2_2`
//! `2_2_common_mechanisms.adoc`.

use crate::state::{Call, State};
use State::*;

/// One row: the states in which the call is allowed for each interface (`None`: not a
/// function of that interface), and where the text says so.
pub struct Row {
    pub call: Call,
    pub cs: Option<&'static [State]>,
    pub me: Option<&'static [State]>,
    pub cite: &'static str,
}

pub const CS_ALL: &[State] = &[
    Instantiated,
    InitializationMode,
    EventMode,
    StepMode,
    Terminated,
];
pub const ME_ALL: &[State] = &[
    Instantiated,
    InitializationMode,
    EventMode,
    ContinuousTimeMode,
    Terminated,
];

pub const TABLE: &[Row] = &[
    // Super state FMU State Settable: every state after instantiation, Terminated included
    // (an fmi3Error in it leads to Terminated, 2_3:24, and fmi3Reset is "called ... after a
    // simulation run", 2_3:181).
    Row {
        call: Call::SetDebugLogging,
        cs: Some(CS_ALL),
        me: Some(ME_ALL),
        cite: "2_3:147-149 (FMU State Settable)",
    },
    Row {
        call: Call::Reset,
        cs: Some(CS_ALL),
        me: Some(ME_ALL),
        cite: "2_3:173-184 (FMU State Settable)",
    },
    Row {
        call: Call::FreeInstance,
        cs: Some(CS_ALL),
        me: Some(ME_ALL),
        cite: "2_3:186-195 (FMU State Settable)",
    },
    Row {
        call: Call::FmuState,
        cs: Some(CS_ALL),
        me: Some(ME_ALL),
        cite: "2_3:197-203 (FMU State Settable)",
    },
    // Instantiated.
    Row {
        call: Call::EnterInitializationMode,
        cs: Some(&[Instantiated]),
        me: Some(&[Instantiated]),
        cite: "2_3:283-291",
    },
    // EnterConfigurationMode: Instantiated (2_3:235), Event Mode in ME only (2_3:663-665),
    // Step Mode in CS (4_2:156-158). Not listed in Continuous-Time Mode (3_2:55-202).
    Row {
        call: Call::EnterConfigurationMode,
        cs: Some(&[Instantiated, StepMode]),
        me: Some(&[Instantiated, EventMode]),
        cite: "2_3:235-243, 2_3:663-665, 4_2:156-158",
    },
    // Only in Configuration and Reconfiguration Mode (2_3:711-719, 2_3:743-744).
    Row {
        call: Call::ExitConfigurationMode,
        cs: Some(&[]),
        me: Some(&[]),
        cite: "2_3:711-719, 2_3:743-744",
    },
    // "can only be called in Model Exchange" (2_3:254, 2_3:273); Event Mode: "Not allowed in
    // Co-Simulation" (2_3:607-611).
    Row {
        call: Call::GetNumberOfContinuousStates,
        cs: None,
        me: Some(&[Instantiated, EventMode]),
        cite: "2_3:245-262, 2_3:607-608",
    },
    Row {
        call: Call::GetNumberOfEventIndicators,
        cs: None,
        me: Some(&[Instantiated, EventMode]),
        cite: "2_3:264-281, 2_3:610-611",
    },
    // Set: Instantiated (2_3:229), Initialization Mode (2_3:356), Event Mode (2_3:555), Step
    // Mode (4_2:52), Continuous-Time Mode (3_2:78). Which variables: checked by the instance.
    Row {
        call: Call::Set,
        cs: Some(&[Instantiated, InitializationMode, EventMode, StepMode]),
        me: Some(&[
            Instantiated,
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
        ]),
        cite: "2_3:229, 2_3:356, 2_3:555, 4_2:52, 3_2:78",
    },
    // Get: Initialization Mode (2_3:360), Event Mode (2_3:558), Step Mode (4_2:60),
    // Continuous-Time Mode (3_2:81), Terminated (2_3:764). Not in the list of Instantiated
    // (2_3:227-291; its equation table mentions start values, 2_3:218, but the list is the rule).
    Row {
        call: Call::Get,
        cs: Some(&[InitializationMode, EventMode, StepMode, Terminated]),
        me: Some(&[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
        ]),
        cite: "2_3:360, 2_3:558, 4_2:60, 3_2:81, 2_3:764",
    },
    // Initialization Mode.
    Row {
        call: Call::ExitInitializationMode,
        cs: Some(&[InitializationMode]),
        me: Some(&[InitializationMode]),
        cite: "2_3:423-438",
    },
    // ME only (2_3:365, and "Not allowed in Co-Simulation" 2_3:597-605, 2_3:768-777);
    // Continuous-Time Mode 3_2:103-123.
    Row {
        call: Call::GetContinuousStates,
        cs: None,
        me: Some(&[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
        ]),
        cite: "2_3:367-380, 2_3:597-599, 3_2:103, 2_3:771-772",
    },
    Row {
        call: Call::GetContinuousStateDerivatives,
        cs: None,
        me: Some(&[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
        ]),
        cite: "2_3:364-365, 2_3:601-602, 3_2:106-107, 2_3:768-769",
    },
    Row {
        call: Call::GetEventIndicators,
        cs: None,
        me: Some(&[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
        ]),
        cite: "2_3:408-409, 2_3:604-605, 3_2:123, 2_3:777-778",
    },
    // Initialization Mode (2_3:382-391, "only ... in Model Exchange"), super state Initialized
    // (2_3:454-457: Event Mode and Continuous-Time Mode), Terminated (2_3:774-775).
    Row {
        call: Call::GetNominalsOfContinuousStates,
        cs: None,
        me: Some(&[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
        ]),
        cite: "2_3:382-391, 2_3:454-457, 2_3:774-775",
    },
    // Directional and adjoint derivatives: Initialization Mode (2_3:402-406), Event Mode
    // (2_3:591-595), Step Mode (4_2:72-76), Continuous-Time Mode (3_2:198-202), Terminated
    // (2_3:780-784).
    Row {
        call: Call::GetDirectionalOrAdjointDerivative,
        cs: Some(&[InitializationMode, EventMode, StepMode, Terminated]),
        me: Some(&[
            InitializationMode,
            EventMode,
            ContinuousTimeMode,
            Terminated,
        ]),
        cite: "2_3:402-406, 2_3:591-595, 4_2:72-76, 3_2:198-202, 2_3:780-784",
    },
    // Clock intervals and shifts: GetShift in Initialization Mode (2_3:411-412); GetInterval
    // there (2_3:414-415) and in Event Mode (2_3:585-589); SetShift and SetInterval in
    // Initialization Mode (2_3:417-421). (The clock table 2_2:583-588 also names SetInterval
    // in Event Mode for tunable clocks, which Event Mode's list does not.)
    Row {
        call: Call::GetShift,
        cs: Some(&[InitializationMode]),
        me: Some(&[InitializationMode]),
        cite: "2_3:411-412",
    },
    Row {
        call: Call::GetInterval,
        cs: Some(&[InitializationMode, EventMode]),
        me: Some(&[InitializationMode, EventMode]),
        cite: "2_3:414-415, 2_3:585-589",
    },
    Row {
        call: Call::SetIntervalOrShift,
        cs: Some(&[InitializationMode]),
        me: Some(&[InitializationMode]),
        cite: "2_3:417-421",
    },
    // Super state Initialized: Event, Step and Continuous-Time Mode.
    Row {
        call: Call::Terminate,
        cs: Some(&[EventMode, StepMode]),
        me: Some(&[EventMode, ContinuousTimeMode]),
        cite: "2_3:440-468 (Initialized)",
    },
    // Event Mode.
    Row {
        call: Call::SetClock,
        cs: Some(&[EventMode]),
        me: Some(&[EventMode]),
        cite: "2_3:561-580",
    },
    Row {
        call: Call::GetClock,
        cs: Some(&[EventMode]),
        me: Some(&[EventMode]),
        cite: "2_3:582-583",
    },
    Row {
        call: Call::EvaluateDiscreteStates,
        cs: Some(&[EventMode]),
        me: Some(&[EventMode]),
        cite: "2_3:613-620",
    },
    Row {
        call: Call::UpdateDiscreteStates,
        cs: Some(&[EventMode]),
        me: Some(&[EventMode]),
        cite: "2_3:623-660",
    },
    Row {
        call: Call::EnterContinuousTimeMode,
        cs: None,
        me: Some(&[EventMode]),
        cite: "2_3:667-675",
    },
    Row {
        call: Call::EnterStepMode,
        cs: Some(&[EventMode]),
        me: None,
        cite: "2_3:677-685",
    },
    // EnterEventMode: from Step Mode in CS (4_2:134-154; only with eventModeUsed, checked by
    // the instance), from Continuous-Time Mode in ME (3_2:180-196).
    Row {
        call: Call::EnterEventMode,
        cs: Some(&[StepMode]),
        me: Some(&[ContinuousTimeMode]),
        cite: "4_2:134-154, 3_2:180-196",
    },
    // Step Mode.
    Row {
        call: Call::DoStep,
        cs: Some(&[StepMode]),
        me: None,
        cite: "4_2:78-86",
    },
    // Step Mode (4_2:69-70) and Terminated ("Not allowed in Model Exchange", 2_3:786-787).
    Row {
        call: Call::GetOutputDerivatives,
        cs: Some(&[StepMode, Terminated]),
        me: None,
        cite: "4_2:69-70, 2_3:786-787",
    },
    // Continuous-Time Mode.
    Row {
        call: Call::SetTime,
        cs: None,
        me: Some(&[ContinuousTimeMode]),
        cite: "3_2:57-76",
    },
    Row {
        call: Call::SetContinuousStates,
        cs: None,
        me: Some(&[ContinuousTimeMode]),
        cite: "3_2:84-101",
    },
    Row {
        call: Call::CompletedIntegratorStep,
        cs: None,
        me: Some(&[ContinuousTimeMode]),
        cite: "3_2:140-159",
    },
    // fmi3GetNumberOfVariableDependencies and fmi3GetVariableDependencies are described in
    // 2_2:981-1007 and appear in no state's list of allowed calls.
    Row {
        call: Call::GetVariableDependencies,
        cs: Some(&[]),
        me: Some(&[]),
        cite: "2_2:981-1007 (in no state's list)",
    },
    // Scheduled Execution only (fmi3ActivateModelPartition, Clock Activation Mode).
    Row {
        call: Call::ActivateModelPartition,
        cs: None,
        me: None,
        cite: "Scheduled Execution only",
    },
];

pub const ALL_STATES: &[State] = &[
    Instantiated,
    InitializationMode,
    EventMode,
    StepMode,
    ContinuousTimeMode,
    Terminated,
];

impl Row {
    /// The row of `call`.
    pub fn of(call: Call) -> &'static Row {
        TABLE
            .iter()
            .find(|r| r.call == call)
            .unwrap_or_else(|| panic!("{call:?} has no row"))
    }

    /// Whether the standard allows the call in `state` of Co-Simulation.
    pub fn cs_allows(&self, state: State) -> bool {
        self.cs.is_some_and(|c| c.contains(&state))
    }

    /// Whether the standard allows the call in `state` of Model Exchange.
    pub fn me_allows(&self, state: State) -> bool {
        self.me.is_some_and(|c| c.contains(&state))
    }

    /// Whether the standard allows the call in `state` of the interface (`me`: Model Exchange).
    pub fn allows(&self, me: bool, state: State) -> bool {
        match me {
            true => self.me_allows(state),
            false => self.cs_allows(state),
        }
    }
}
