//! The FMI 3.0 state machine of `fmi3_slave::state` against the table written independently
//! of it from the standard's text (`fmi3_slave::standard`, each row citing file:line): every
//! call in every state of Co-Simulation and of Model Exchange.

use fmi3_slave::standard::{ALL_STATES, CS_ALL, ME_ALL, TABLE};
use fmi3_slave::state::{Call, Interface};

#[test]
fn every_call_is_in_the_table_once() {
    for call in Call::ALL {
        let n = TABLE.iter().filter(|r| r.call == *call).count();
        assert_eq!(n, 1, "{call:?} is in the table {n} times");
    }
    assert_eq!(TABLE.len(), Call::ALL.len());
}

#[test]
fn the_states_of_each_interface() {
    for (interface, states) in [
        (Interface::CoSimulation, CS_ALL),
        (Interface::ModelExchange, ME_ALL),
    ] {
        for &s in ALL_STATES {
            assert_eq!(
                interface.has_state(s),
                states.contains(&s),
                "{interface:?} {s:?}"
            );
        }
    }
}

#[test]
fn every_call_in_every_state_matches_the_standard() {
    let mut checked = 0;
    for row in TABLE {
        for (interface, cells) in [
            (Interface::CoSimulation, row.cs),
            (Interface::ModelExchange, row.me),
        ] {
            assert_eq!(
                row.call.belongs_to(interface),
                cells.is_some(),
                "{:?} belongs to {interface:?}? ({})",
                row.call,
                row.cite
            );
            for &s in ALL_STATES {
                let expected = cells.is_some_and(|c| c.contains(&s));
                assert_eq!(
                    row.call.allowed_in(interface, s),
                    expected,
                    "{:?} in {interface:?} {s:?} ({})",
                    row.call,
                    row.cite
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, TABLE.len() * 2 * ALL_STATES.len());
}

#[test]
fn the_names_are_the_c_functions() {
    assert_eq!(Call::DoStep.name(), "fmi3DoStep");
    assert_eq!(Call::EnterStepMode.name(), "fmi3EnterStepMode");
    assert_eq!(
        Call::UpdateDiscreteStates.name(),
        "fmi3UpdateDiscreteStates"
    );
    for call in Call::ALL {
        assert!(call.name().starts_with("fmi3"), "{call:?}: {}", call.name());
    }
}
