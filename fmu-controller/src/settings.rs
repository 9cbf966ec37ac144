//! What the controller runs with, decoded from its parameters and checked: the nominal model,
//! the reference, the gains, the cost, the learning law and the safeguard. Decoding is apart
//! from stepping: [`Settings::from_parameters`] is the one place that turns parameter values
//! into typed settings, and refuses values the laws cannot run with (naming the parameter).

use fmi2_slave::Values;
use serde::{Deserialize, Serialize};

use crate::cost::{Cost, CostKind};
use crate::cycle_es::CycleEsParams;
use crate::gains::{Gains, Refusal};
use crate::held::Coupling;
use crate::law::NominalModel;
use crate::mes::{Integration, MesParams, Schedule};
use crate::prediction::Extrapolation;
use crate::reference::Reference;
use crate::variables::{Parameters, PHYSICAL};
use crate::window_ls::WindowLsParams;
use fmu_plant::physics::{Params, State};

/// Everything fixed for a run (the controller FMU's parameters).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    pub model: NominalModel,
    pub reference: Reference,
    pub nominal: Gains,
    pub cost: Cost,
    pub learning: bool,
    pub mes: MesParams,
    /// Never apply gains that are not admissible (non-Hurwitz or k ≤ 0) or beyond the
    /// sampled-data limit: keep the last applied ones instead.
    pub safeguard: bool,
    /// The safeguard also refuses gains whose fastest error pole (robust term at its bound)
    /// times the communication step exceeds this ([`crate::gains::SampledLimit`]); 0:
    /// Routh–Hurwitz only.
    pub sampled_margin: f64,
    /// Which learner tunes the gains, and the external-gains mode.
    pub tuner: TunerSettings,
    /// How the output derivatives of u are computed (coupling `Derivatives`).
    pub extrapolation: Extrapolation,
    /// What the master does with u.
    pub coupling: Coupling,
    /// What the safeguard applies instead of a refused candidate.
    pub safeguard_mode: SafeguardMode,
    /// The safeguard's physical envelope check (None: off).
    pub envelope: Option<Envelope>,
}

/// What the safeguard applies when it refuses a candidate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SafeguardMode {
    /// The last applied gains stay (the gains and Q freeze until a candidate passes).
    Keep,
    /// The admissible point furthest toward the candidate on the segment from the last
    /// applied gains: the gains, and Q with them, keep moving with the dither.
    Project,
    /// As `Project`, and first the learner's centre (the paper's law: nominal + its integrator
    /// states) is pulled back inside the admissible set when it has left it (anti-windup), so
    /// that the dither shrunk toward it always has room to move.
    ProjectCentre,
}

/// The safeguard's envelope: a candidate's cycle, predicted with the nominal model at the four
/// corners of the uncertainty bounds (delta_stiffness_max, delta_damping_max) from the reset
/// state, must keep the gap b + x above `gap_margin` and |i| below `current_max`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    pub gap_margin: f64,
    pub current_max: f64,
}

impl Envelope {
    /// The plants the envelope predicts: the corners of the uncertainty bounds and points
    /// between along delta_stiffness (fractions of delta_stiffness_max, delta_damping_max); the
    /// nominal plant alone when the bounds are 0. The points between matter: the gains in
    /// force often fail at the softest corner, which then cannot protect a plant between
    /// (measured: a campaign draw at delta_stiffness = -68 N/m with bounds 158 N/m).
    pub fn corners(settings: &Settings) -> &'static [(f64, f64)] {
        let m = &settings.model;
        if m.delta_stiffness_max == 0.0 && m.delta_damping_max == 0.0 {
            &[(0.0, 0.0)]
        } else {
            &[
                (1.0, 1.0),
                (1.0, -1.0),
                (0.5, 1.0),
                (0.0, 1.0),
                (-0.25, 1.0),
                (-0.5, 1.0),
                (-0.5, -1.0),
                (-0.75, 1.0),
                (-1.0, 1.0),
                (-1.0, -1.0),
            ]
        }
    }

    /// The check at one corner (`reset`: the plant's reset position and velocity).
    pub fn check_corner(
        &self,
        settings: &Settings,
        gains: &Gains,
        reset: [f64; 2],
        (sk, se): (f64, f64),
    ) -> Result<(), Refusal> {
        let m = &settings.model;
        let (dk, de) = (sk * m.delta_stiffness_max, se * m.delta_damping_max);
        let plant = Params {
            spring_stiffness: m.plant.spring_stiffness + dk,
            damping: m.plant.damping + de,
            ..m.plant
        };
        let refusal = |extremes| Refusal::Envelope {
            delta_stiffness: dk,
            delta_damping: de,
            extremes,
            gap_margin: self.gap_margin,
            current_max: self.current_max,
        };
        let Some(i) = plant.holding_current(reset[0]) else {
            return Err(refusal(None));
        };
        let start = State {
            x: reset[0],
            v: reset[1],
            i,
        };
        match crate::monolithic::cycle_extremes(
            &plant,
            &start,
            m,
            &settings.reference,
            gains,
            ENVELOPE_RTOL,
        ) {
            Ok(e) if e.min_gap >= self.gap_margin && e.max_current <= self.current_max => Ok(()),
            Ok(e) => Err(refusal(Some(e))),
            Err(_) => Err(refusal(None)),
        }
    }
}

/// The predicted cycles' tolerance: the envelope is a margin, not a measurement.
const ENVELOPE_RTOL: f64 = 1e-6;

/// The learning law: the paper's (default) or one of the normalised per-cycle learners.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LearnerKind {
    /// Eq. `partial_para_estimat` with the amplitude schedule ([`crate::mes::Mes`]).
    Paper,
    /// Per-cycle extremum seeking in normalised coordinates ([`crate::cycle_es::CycleEs`]).
    CycleEs,
    /// Window least squares with orthogonal dithers and a trust region
    /// ([`crate::window_ls::WindowLs`]).
    WindowLs,
}

impl LearnerKind {
    /// The value of the `learner` parameter: 1 paper, 2 per-cycle ES, 3 window least squares.
    pub fn from_code(code: i32) -> Option<LearnerKind> {
        match code {
            1 => Some(LearnerKind::Paper),
            2 => Some(LearnerKind::CycleEs),
            3 => Some(LearnerKind::WindowLs),
            _ => None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TunerSettings {
    pub kind: LearnerKind,
    /// Box of θ = ln(K / K_nominal) for the normalised learners.
    pub theta_min: [f64; 4],
    pub theta_max: [f64; 4],
    pub cycle_es: CycleEsParams,
    pub window_ls: WindowLsParams,
    /// Gains come from outside (`K1_external`..`k_external`) at every cycle start, through
    /// the safeguard; the learner does not learn.
    pub external: bool,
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
            safeguard: p.safeguard,
            sampled_margin: p.sampled_margin,
            tuner: TunerSettings::from_parameters(p)?,
            extrapolation,
            coupling,
            safeguard_mode: match p.safeguard_mode {
                1 => SafeguardMode::Keep,
                2 => SafeguardMode::Project,
                3 => SafeguardMode::ProjectCentre,
                other => {
                    return Err(refuse(
                        "safeguard_mode",
                        format!(
                            "{other} must be 1 (keep the last gains), 2 (project) or 3 (project, the centre pulled back inside)"
                        ),
                    ))
                }
            },
            envelope: p.envelope.then_some(Envelope {
                gap_margin: p.gap_margin,
                current_max: p.current_max,
            }),
        })
    }
}

impl TunerSettings {
    fn from_parameters(p: &Parameters) -> Result<TunerSettings, ParameterError> {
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

/// The first field in which two settings differ, for a message.
pub fn first_difference(a: &Settings, b: &Settings) -> String {
    macro_rules! fields {
        ($($f:ident),*) => {
            $(if a.$f != b.$f {
                return format!("{} is {:?} in the model and {:?} from the values", stringify!($f), a.$f, b.$f);
            })*
        };
    }
    fields!(
        model,
        reference,
        nominal,
        cost,
        learning,
        mes,
        safeguard,
        sampled_margin,
        tuner,
        extrapolation,
        coupling
    );
    "no field differs".into()
}
