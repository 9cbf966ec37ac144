//! Clocks of a model: variables of type `fmi3Clock` (FMI 3.0 §2.2, "Clocks"), which only the FMI
//! 3.0 layer (`fmi3-slave`) serves. FMI 2.0 has no clocks: its modelDescription.xml, its
//! GUID and its C functions never see this list ([`crate::Model::CLOCKS`]), so an FMU that
//! declares clocks is byte for byte the same FMI 2.0 FMU.
//!
//! Every clock of the project is `triggered` (`intervalVariability="triggered"`): an input clock
//! is activated by the importer with fmi3SetClock in Event Mode, an output clock by the FMU, and
//! no interval or shift function applies to either (the table of clock types,
//! `2_2_common_mechanisms.adoc:553-624` at FMI 3.0.2).

use crate::variables::{Causality, Variable, Vr};

/// One clock. Its value reference follows the variable table's: the clocks are numbered after
/// the last variable, in list order ([`check_clocks`]), so that value reference = position in
/// the variables and then the clocks.
#[derive(Clone, Copy, Debug)]
pub struct Clock {
    pub vr: Vr,
    pub name: &'static str,
    /// [`Causality::Input`] (activated by the importer) or [`Causality::Output`] (by the FMU).
    pub causality: Causality,
    /// `canBeDeactivated`: whether the importer may set the clock inactive with fmi3SetClock
    /// during the event iteration (`2_3_common_states.adoc:574`). The constructors say `false`.
    pub can_be_deactivated: bool,
    pub description: &'static str,
}

impl Clock {
    /// A `triggered` input clock.
    pub const fn input_triggered(vr: Vr, name: &'static str, description: &'static str) -> Self {
        Clock {
            vr,
            name,
            causality: Causality::Input,
            can_be_deactivated: false,
            description,
        }
    }

    /// A `triggered` output clock.
    pub const fn output_triggered(vr: Vr, name: &'static str, description: &'static str) -> Self {
        Clock {
            vr,
            name,
            causality: Causality::Output,
            can_be_deactivated: false,
            description,
        }
    }
}

/// Check the clocks of a model against its variable table: value reference = the number of
/// variables plus the position in the list, names unique among variables and clocks, a
/// description, causality input or output.
pub fn check_clocks(vars: &[Variable], clocks: &[Clock]) -> Result<(), String> {
    for (i, c) in clocks.iter().enumerate() {
        let expected = (vars.len() + i) as Vr;
        if c.vr != expected {
            return Err(format!(
                "clock '{}' has value reference {}, expected {expected} (the clocks follow the {} variables in list order)",
                c.name,
                c.vr,
                vars.len()
            ));
        }
        if vars.iter().any(|v| v.name == c.name) || clocks[..i].iter().any(|d| d.name == c.name) {
            return Err(format!("clock name '{}' is used twice", c.name));
        }
        if c.description.is_empty() {
            return Err(format!("clock '{}' has no description", c.name));
        }
        if !matches!(c.causality, Causality::Input | Causality::Output) {
            return Err(format!(
                "clock '{}' has causality {}: only input and output clocks are served",
                c.name,
                c.causality.xml_name()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const VARS: &[Variable] = &[
        Variable::input(0, "u", 0.0, "V", "Voltage"),
        Variable::output(1, "y", "m", "Position"),
    ];

    #[test]
    fn clocks_follow_the_variables() {
        assert_eq!(
            check_clocks(VARS, &[Clock::input_triggered(2, "tick", "A tick")]),
            Ok(())
        );
        let e = check_clocks(VARS, &[Clock::input_triggered(1, "tick", "A tick")]).unwrap_err();
        assert!(e.contains("value reference 1, expected 2"), "{e}");
        let e = check_clocks(VARS, &[Clock::input_triggered(2, "u", "A tick")]).unwrap_err();
        assert!(e.contains("'u' is used twice"), "{e}");
        let e = check_clocks(VARS, &[Clock::output_triggered(2, "tick", "")]).unwrap_err();
        assert!(e.contains("no description"), "{e}");
        let mut local = Clock::input_triggered(2, "tick", "A tick");
        local.causality = Causality::Local;
        let e = check_clocks(VARS, &[local]).unwrap_err();
        assert!(e.contains("causality local"), "{e}");
    }
}
