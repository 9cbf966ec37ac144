//! What the controller runs with, decoded from its parameters and checked: the nominal model,
//! the reference, the gains, the cost, the learning law and the safeguard. Decoding is apart
//! from stepping: [`Settings::from_parameters`] is the one place that turns parameter values
//! into typed settings, and refuses values the laws cannot run with (naming the parameter).

use fmi2_slave::Values;
use serde::{Deserialize, Serialize};

use crate::closed_loop::Extrapolation;
use crate::cost::{Cost, CostKind};
use crate::coupling::Coupling;
use crate::gains::Gains;
use crate::law::NominalModel;
use crate::learners::coords::Coords;
use crate::learners::cycle_es::{CycleEs, CycleEsParams};
use crate::learners::paper::{Integration, Mes, MesParams, Paper, Schedule};
use crate::learners::window_ls::{WindowLs, WindowLsParams};
use crate::learners::{LearnerKind, LearningLaw, TunerSettings};
use crate::reference::Reference;
use crate::safeguard::envelope::Envelope;
use crate::safeguard::{Context, SafeguardMode, SafeguardSettings};
use crate::variables::{Parameters, PHYSICAL};

/// Everything fixed for a run (the controller FMU's parameters).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub model: NominalModel,
    pub reference: Reference,
    pub nominal: Gains,
    pub cost: Cost,
    pub learning: bool,
    pub mes: MesParams,
    /// Never apply gains that are not admissible (non-Hurwitz or k ≤ 0), beyond the
    /// sampled-data limit or outside the envelope (None: the safeguard is off and every
    /// candidate is applied as it is; [`crate::safeguard`]).
    pub safeguard: Option<SafeguardSettings>,
    /// Which learner tunes the gains, and the external-gains mode.
    pub tuner: TunerSettings,
    /// How the output derivatives of u are computed (coupling `Derivatives`).
    pub extrapolation: Extrapolation,
    /// What the master does with u.
    pub coupling: Coupling,
}

/// A parameter value the controller cannot run with.
#[derive(Clone, Debug, PartialEq)]
pub struct ParameterError {
    /// The parameter (or the group of parameters) at fault.
    pub parameter: String,
    /// What is wrong, with the value.
    pub reason: String,
}

impl std::fmt::Display for ParameterError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "parameter {}: {}", self.parameter, self.reason)
    }
}

fn refuse(parameter: &str, reason: impl Into<String>) -> ParameterError {
    ParameterError {
        parameter: parameter.to_string(),
        reason: reason.into(),
    }
}

impl Settings {
    /// The settings of the parameter values in `values`.
    pub fn from_values(values: &Values) -> Result<Settings, ParameterError> {
        Settings::from_parameters(&Parameters::from_values(values), values)
    }

    /// The settings of the parameters `p` (the physical ones read from `values` through the
    /// plant's decoder).
    pub fn from_parameters(p: &Parameters, values: &Values) -> Result<Settings, ParameterError> {
        let plant = fmu_plant::physical::params(values, &PHYSICAL);
        plant
            .validate()
            .map_err(|e| refuse("of the nominal model", e))?;
        if !(p.cycle_time > 0.0) {
            return Err(refuse(
                "cycle_time",
                format!("{} s must be positive", p.cycle_time),
            ));
        }
        let kind = CostKind::from_code(p.cost_kind).ok_or_else(|| {
            refuse(
                "cost_kind",
                format!("{} must be 1 (terminal) or 2 (integral)", p.cost_kind),
            )
        })?;
        let integration = Integration::from_code(p.mes_integration).ok_or_else(|| {
            refuse(
                "mes_integration",
                format!(
                    "{} must be 1 (held Q) or 2 (finished cycle)",
                    p.mes_integration
                ),
            )
        })?;
        let frequencies = [p.w_k1, p.w_k2, p.w_k3, p.w_k];
        if let Some(w) = frequencies.iter().find(|w| !(**w > 0.0)) {
            return Err(refuse(
                "w_K1..w_k",
                format!("dither frequencies must be positive, got {w} rad/s"),
            ));
        }
        if !(p.sampled_margin >= 0.0 && p.sampled_margin.is_finite()) {
            return Err(refuse(
                "sampled_margin",
                format!("{} must be finite and >= 0", p.sampled_margin),
            ));
        }
        let extrapolation = Extrapolation::from_code(p.u_derivative).ok_or_else(|| {
            refuse(
                "u_derivative",
                format!(
                    "{} must be 1 (predictive), 2 (tangent) or 3 (backward difference)",
                    p.u_derivative
                ),
            )
        })?;
        let coupling = Coupling::from_code(p.coupling).ok_or_else(|| {
            refuse(
                "coupling",
                format!(
                    "{} must be 1 (derivatives), 2 (Jacobi, held), 3 (plant first, held) or 4 (automatic)",
                    p.coupling
                ),
            )
        })?;
        if !(p.cost_bound == 0.0 || (p.cost_bound >= 1.0 && p.cost_bound.is_finite())) {
            return Err(refuse(
                "cost_bound",
                format!(
                    "{} must be 0 (off) or finite and >= 1 (the best cycle's gains must pass their own bound)",
                    p.cost_bound
                ),
            ));
        }
        let mode = SafeguardMode::from_code(p.safeguard_mode).ok_or_else(|| {
            refuse(
                "safeguard_mode",
                format!(
                    "{} must be 1 (keep the last gains), 2 (project) or 3 (project, the centre pulled back inside)",
                    p.safeguard_mode
                ),
            )
        })?;
        Ok(Settings {
            model: NominalModel {
                plant,
                delta_stiffness_max: p.delta_stiffness_max,
                delta_damping_max: p.delta_damping_max,
            },
            reference: Reference {
                stroke: p.stroke,
                cycle_time: p.cycle_time,
            },
            nominal: Gains {
                k1: p.k1_nominal,
                k2: p.k2_nominal,
                k3: p.k3_nominal,
                k: p.k_nominal,
            },
            cost: Cost {
                kind,
                weights: [p.c1, p.c2, p.c3],
                control_weight: p.c_u,
                scale: p.cost_scale,
            },
            learning: p.learning,
            mes: MesParams {
                amplitudes: [p.a_k1, p.a_k2, p.a_k3, p.a_k],
                frequencies,
                amplitude_schedule: p.amplitude_schedule,
                integration,
                schedule: Schedule::from_code(p.amplitude_schedule_mode).ok_or_else(|| {
                    refuse(
                        "amplitude_schedule_mode",
                        format!(
                            "{} must be 1 (the paper's a Q(1)/2, a Q(1)/3) or 2 (a/2, a/3)",
                            p.amplitude_schedule_mode
                        ),
                    )
                })?,
            },
            safeguard: p.safeguard.then_some(SafeguardSettings {
                mode,
                sampled_margin: p.sampled_margin,
                envelope: p.envelope.then_some(Envelope {
                    gap_margin: p.gap_margin,
                    current_max: p.current_max,
                }),
                cost_bound: p.cost_bound,
            }),
            tuner: tuner_settings(p)?,
            extrapolation,
            coupling,
        })
    }
}

/// The learners' settings of the parameters `p`, their learning parameters checked.
fn tuner_settings(p: &Parameters) -> Result<TunerSettings, ParameterError> {
    let kind = LearnerKind::from_code(p.learner).ok_or_else(|| {
        refuse(
            "learner",
            format!(
                "{} must be 1 (paper), 2 (per-cycle ES) or 3 (window least squares)",
                p.learner
            ),
        )
    })?;
    let settings = TunerSettings {
        kind,
        theta_min: [p.theta_min; 4],
        theta_max: [
            p.theta_max_k1,
            p.theta_max_k2,
            p.theta_max_k3,
            p.theta_max_k,
        ],
        cycle_es: CycleEsParams {
            frequencies: [p.es_w_k1, p.es_w_k2, p.es_w_k3, p.es_w_k],
            amplitude: p.es_amplitude,
            amplitude_floor: p.es_amplitude_floor,
            gain: p.es_gain,
            washout: p.es_washout,
            margin: p.es_frequency_margin,
        },
        window_ls: WindowLsParams {
            window: p.ls_window.max(0) as u32,
            step: p.ls_step,
            step_max: p.ls_step_max,
            step_min: p.ls_step_min,
            grow: p.ls_grow,
            shrink: p.ls_shrink,
            dither: p.ls_dither,
            dither_floor: p.ls_dither_floor,
            probe: p.ls_probe,
        },
        external: p.external_gains,
    };
    // Refuse bad learning parameters at initialization, with the reason.
    match kind {
        LearnerKind::CycleEs => settings
            .cycle_es
            .check()
            .map_err(|e| refuse("es_* (learner 2)", e))?,
        LearnerKind::WindowLs => settings
            .window_ls
            .check()
            .map_err(|e| refuse("ls_* (learner 3)", e))?,
        LearnerKind::Paper => {}
    }
    Ok(settings)
}

/// The gains an external tuner set for the next cycle (`K1_external`..`k_external`).
pub fn external_gains(p: &Parameters) -> Gains {
    Gains {
        k1: p.k1_external,
        k2: p.k2_external,
        k3: p.k3_external,
        k: p.k_external,
    }
}

impl Settings {
    /// The learning law these settings choose, at the start of the first cycle (time t0).
    pub fn law(&self, t0: f64) -> Result<LearningLaw, String> {
        let t = &self.tuner;
        Ok(if t.external {
            LearningLaw::External
        } else if !self.learning {
            LearningLaw::Passive
        } else {
            match t.kind {
                LearnerKind::Paper => LearningLaw::Paper(Paper {
                    mes: Mes::new(self.mes, t0),
                    nominal: self.nominal,
                }),
                kind => {
                    let coords = Coords::new(&self.nominal, t.theta_min, t.theta_max)?;
                    match kind {
                        LearnerKind::CycleEs => {
                            LearningLaw::CycleEs(CycleEs::new(t.cycle_es, coords)?)
                        }
                        _ => LearningLaw::WindowLs(WindowLs::new(t.window_ls, coords)?),
                    }
                }
            }
        })
    }

    /// What the safeguard's verdicts need (None: the safeguard is off).
    pub fn safeguard_context(&self) -> Option<Context<'_>> {
        self.safeguard.as_ref().map(|settings| Context {
            settings,
            model: &self.model,
            reference: &self.reference,
            nominal: &self.nominal,
            cost: &self.cost,
        })
    }

    /// The safeguard's mode (Keep when it is off: nothing is refused then).
    pub fn safeguard_mode(&self) -> SafeguardMode {
        self.safeguard.map_or(SafeguardMode::Keep, |s| s.mode)
    }
}

/// The first field in which two settings differ, for a message, named by its parameter where
/// one parameter sets it. Every field is compared: the destructuring below lists them all.
pub fn first_difference(a: &Settings, b: &Settings) -> String {
    let Settings {
        model,
        reference,
        nominal,
        cost,
        learning,
        mes,
        safeguard,
        tuner,
        extrapolation,
        coupling,
    } = a;
    macro_rules! differs {
        ($name:expr, $x:expr, $y:expr) => {
            if $x != $y {
                return format!(
                    "{} is {:?} in the model and {:?} from the values",
                    $name, $x, $y
                );
            }
        };
    }
    differs!("model", model, &b.model);
    differs!("reference", reference, &b.reference);
    differs!("nominal", nominal, &b.nominal);
    differs!("cost", cost, &b.cost);
    differs!("learning", learning, &b.learning);
    differs!("mes", mes, &b.mes);
    match (safeguard, &b.safeguard) {
        (Some(x), Some(y)) => {
            let SafeguardSettings {
                mode,
                sampled_margin,
                envelope,
                cost_bound,
            } = x;
            differs!("safeguard_mode", mode, &y.mode);
            differs!("sampled_margin", sampled_margin, &y.sampled_margin);
            differs!("envelope", envelope, &y.envelope);
            differs!("cost_bound", cost_bound, &y.cost_bound);
        }
        (x, y) => differs!("safeguard", &x.is_some(), &y.is_some()),
    }
    differs!("tuner", tuner, &b.tuner);
    differs!("extrapolation", extrapolation, &b.extrapolation);
    differs!("coupling", coupling, &b.coupling);
    "no field differs".into()
}

/// The settings of the start values with the Integer parameter `name` set to `code` (the unit
/// tests' settings).
#[cfg(test)]
pub(crate) fn settings_with(name: &str, code: i32) -> Settings {
    let mut values = fmi2_slave::Values::from_start(crate::VARIABLES);
    let v = crate::VARIABLES
        .iter()
        .find(|v| v.name == name)
        .expect("a parameter of the table");
    values.set_i(v.vr, code);
    Settings::from_values(&values).unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_difference_names_the_parameter_of_every_field() {
        let a = settings_with("safeguard_mode", 3);
        let b = settings_with("safeguard_mode", 1);
        let why = first_difference(&a, &b);
        assert!(why.starts_with("safeguard_mode is"), "{why}");
        assert_eq!(first_difference(&a, &a), "no field differs");
        let c = settings_with("coupling", 2);
        assert!(first_difference(&a, &c).starts_with("coupling is"));
        let mut e = a;
        e.safeguard.as_mut().unwrap().cost_bound = 3.0;
        assert!(first_difference(&a, &e).starts_with("cost_bound is"));
        let d = Settings {
            safeguard: None,
            ..a
        };
        assert!(first_difference(&a, &d).starts_with("safeguard is true"));
    }
}
