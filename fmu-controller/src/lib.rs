//! The learning controller FMU (`mes_controller`): the robust input-output linearizing
//! controller of Theorem 1 (eq. `example_u`) whose gains are auto-tuned once per cycle by
//! multi-parametric extremum seeking (Theorem 2, eqs. `partial_para_estimat`, `gains_update`).
//! The control laws are plain Rust modules; this file is the variable table and the glue.

pub mod cost;
pub mod cycle_es;
pub mod gains;
pub mod law;
pub mod learner;
pub mod mes;
pub mod monolithic;
pub mod prediction;
pub mod reference;
pub mod window_ls;

use fmi2_slave::{
    Capabilities, DefaultExperiment, EventLog, InputPolynomial, Model, ModelInfo, StepError,
    Values, Variable,
};
use serde::{Deserialize, Serialize};

use cost::{Cost, CostKind};
use cycle_es::CycleEsParams;
use gains::Gains;
use law::{Measurement, NominalModel};
use learner::{Learner, LearnerKind, Settings, TunerSettings};
use mes::{Integration, MesParams};
use prediction::{ClosedLoop, Extrapolation};
use reference::{RefPoint, Reference};
use window_ls::WindowLsParams;

/// Value references: the position in [`VARIABLES`].
pub mod vr {
    use fmi2_slave::Vr;
    pub const MASS: Vr = 0;
    pub const COIL_RESISTANCE: Vr = 1;
    pub const DAMPING: Vr = 2;
    pub const SPRING_STIFFNESS: Vr = 3;
    pub const SPRING_REST_POSITION: Vr = 4;
    pub const COIL_A: Vr = 5;
    pub const COIL_B: Vr = 6;
    pub const DELTA_STIFFNESS_MAX: Vr = 7;
    pub const DELTA_DAMPING_MAX: Vr = 8;
    pub const CYCLE_TIME: Vr = 9;
    pub const STROKE: Vr = 10;
    pub const K1_NOMINAL: Vr = 11;
    pub const K2_NOMINAL: Vr = 12;
    pub const K3_NOMINAL: Vr = 13;
    pub const K_NOMINAL: Vr = 14;
    pub const C1: Vr = 15;
    pub const C2: Vr = 16;
    pub const C3: Vr = 17;
    pub const COST_SCALE: Vr = 18;
    pub const COST_KIND: Vr = 19;
    pub const C_U: Vr = 20;
    pub const LEARNING: Vr = 21;
    pub const A_K1: Vr = 22;
    pub const A_K2: Vr = 23;
    pub const A_K3: Vr = 24;
    pub const A_K: Vr = 25;
    pub const W_K1: Vr = 26;
    pub const W_K2: Vr = 27;
    pub const W_K3: Vr = 28;
    pub const W_K: Vr = 29;
    pub const AMPLITUDE_SCHEDULE: Vr = 30;
    pub const SAFEGUARD: Vr = 31;
    pub const MES_INTEGRATION: Vr = 32;
    pub const U_DERIVATIVE: Vr = 33;
    pub const X: Vr = 34;
    pub const V: Vr = 35;
    pub const ACC: Vr = 36;
    pub const I: Vr = 37;
    pub const CYCLE: Vr = 38;
    pub const U: Vr = 39;
    pub const K1: Vr = 40;
    pub const K2: Vr = 41;
    pub const K3: Vr = 42;
    pub const K: Vr = 43;
    pub const Q: Vr = 44;
    pub const ITERATION: Vr = 45;
    pub const Z1: Vr = 46;
    pub const Z2: Vr = 47;
    pub const Z3: Vr = 48;
    pub const X_REF: Vr = 49;
    pub const V_REF: Vr = 50;
    pub const A_REF: Vr = 51;
    pub const Q_FIRST: Vr = 52;
    pub const GAINS_REJECTED: Vr = 53;
    pub const REJECTIONS: Vr = 54;
    pub const K1_CANDIDATE: Vr = 55;
    pub const K2_CANDIDATE: Vr = 56;
    pub const K3_CANDIDATE: Vr = 57;
    pub const K_CANDIDATE: Vr = 58;
    pub const AMPLITUDE_LEVEL: Vr = 59;
    // Issue 6: normalised learners and external gains (appended; never renumber).
    pub const LEARNER: Vr = 60;
    pub const THETA_MAX_K1: Vr = 61;
    pub const THETA_MAX_K2: Vr = 62;
    pub const THETA_MAX_K3: Vr = 63;
    pub const THETA_MAX_K: Vr = 64;
    pub const THETA_MIN: Vr = 65;
    pub const ES_W_K1: Vr = 66;
    pub const ES_W_K2: Vr = 67;
    pub const ES_W_K3: Vr = 68;
    pub const ES_W_K: Vr = 69;
    pub const ES_AMPLITUDE: Vr = 70;
    pub const ES_AMPLITUDE_FLOOR: Vr = 71;
    pub const ES_GAIN: Vr = 72;
    pub const ES_WASHOUT: Vr = 73;
    pub const ES_FREQUENCY_MARGIN: Vr = 74;
    pub const LS_WINDOW: Vr = 75;
    pub const LS_STEP: Vr = 76;
    pub const LS_STEP_MAX: Vr = 77;
    pub const LS_STEP_MIN: Vr = 78;
    pub const LS_GROW: Vr = 79;
    pub const LS_SHRINK: Vr = 80;
    pub const LS_DITHER: Vr = 81;
    pub const LS_DITHER_FLOOR: Vr = 82;
    pub const EXTERNAL_GAINS: Vr = 83;
    pub const K1_EXTERNAL: Vr = 84;
    pub const K2_EXTERNAL: Vr = 85;
    pub const K3_EXTERNAL: Vr = 86;
    pub const K_EXTERNAL: Vr = 87;
    pub const K1_CENTRE: Vr = 88;
    pub const K2_CENTRE: Vr = 89;
    pub const K3_CENTRE: Vr = 90;
    pub const K_CENTRE: Vr = 91;
    pub const SAMPLED_MARGIN: Vr = 92;
    pub const LS_PROBE: Vr = 93;
}

/// The plant's reset state with the default parameters (x_start, v_start, the true
/// acceleration there and the holding current), used as the inputs' start values so that the
/// controller alone initializes to a defined voltage.
pub const START_X: f64 = 1e-5;
pub const START_V: f64 = 1e-4;
pub const START_ACC: f64 = -7.53 * 1e-4 / 0.27;
pub const START_I: f64 = 0.649_562_790_022_503;

const MEASURED: &[fmi2_slave::Vr] = &[vr::X, vr::V, vr::ACC, vr::I];

pub const VARIABLES: &[Variable] = &[
    Variable::parameter(vr::MASS, "mass", 0.27, "kg", "Nominal armature mass m").with_min(0.0),
    Variable::parameter(vr::COIL_RESISTANCE, "coil_resistance", 6.0, "Ohm", "Nominal coil resistance R").with_min(0.0),
    Variable::parameter(vr::DAMPING, "damping", 7.53, "kg/s", "Nominal damping eta"),
    Variable::parameter(vr::SPRING_STIFFNESS, "spring_stiffness", 1.58e5, "N/m", "Nominal spring stiffness k"),
    Variable::parameter(vr::SPRING_REST_POSITION, "spring_rest_position", 8e-3, "m", "Spring rest position x0"),
    Variable::parameter(vr::COIL_A, "coil_a", 14.96e-6, "N.m2/A2", "Coil constant a").with_min(0.0),
    Variable::parameter(vr::COIL_B, "coil_b", 4e-5, "m", "Coil constant b").with_min(0.0),
    Variable::parameter(vr::DELTA_STIFFNESS_MAX, "delta_stiffness_max", 0.0, "N/m", "Bound on |true - nominal stiffness|, in d2")
        .with_min(0.0),
    Variable::parameter(vr::DELTA_DAMPING_MAX, "delta_damping_max", 0.0, "kg/s", "Bound on |true - nominal damping|, in d2")
        .with_min(0.0),
    Variable::parameter(vr::CYCLE_TIME, "cycle_time", 1.0, "s", "Duration t_f of the reference motion (one cycle)").with_min(0.0),
    Variable::parameter(vr::STROKE, "stroke", 5e-4, "m", "Final position x_f of the reference"),
    Variable::parameter(vr::K1_NOMINAL, "K1_nominal", -500.0, "1/s3", "Nominal gain K1 (on z1)"),
    Variable::parameter(vr::K2_NOMINAL, "K2_nominal", -125.0, "1/s2", "Nominal gain K2 (on z2)"),
    Variable::parameter(vr::K3_NOMINAL, "K3_nominal", -26.0, "1/s", "Nominal gain K3 (on z3)"),
    Variable::parameter(vr::K_NOMINAL, "k_nominal", 1.0, "1", "Nominal robust (Lyapunov reconstruction) gain k > 0"),
    Variable::parameter(vr::C1, "C1", 500.0, "1", "Cost weight on z1 (scaled by cost_scale)").with_min(0.0),
    Variable::parameter(vr::C2, "C2", 500.0, "1", "Cost weight on z2 (scaled by cost_scale)").with_min(0.0),
    Variable::parameter(vr::C3, "C3", 10.0, "1", "Cost weight on z3 (scaled by cost_scale)").with_min(0.0),
    Variable::parameter(
        vr::COST_SCALE,
        "cost_scale",
        1000.0,
        "1",
        "Factor applied to z before weighting: 1000 means z in mm, mm/s, mm/s2, the units the paper's weights imply",
    )
    .with_min(0.0),
    Variable::parameter_integer(
        vr::COST_KIND,
        "cost_kind",
        1,
        "1: terminal cost C1 z1^2 + C2 z2^2 + C3 z3^2 at the cycle end (eq. cost_function_example); \
         2: integral over the cycle of the same plus C_u u^2 (eq. cost_function2)",
    )
    .with_min(1.0)
    .with_max(2.0),
    Variable::parameter(vr::C_U, "C_u", 0.0, "1/V2", "Weight of u^2 in the integral cost (cost_kind = 2)").with_min(0.0),
    Variable::parameter_boolean(vr::LEARNING, "learning", true, "Auto-tune the gains by extremum seeking; false: passive controller"),
    Variable::parameter(vr::A_K1, "a_K1", 200.0, "1/s3", "Dither amplitude of K1"),
    Variable::parameter(vr::A_K2, "a_K2", 120.0, "1/s2", "Dither amplitude of K2"),
    Variable::parameter(vr::A_K3, "a_K3", 20.0, "1/s", "Dither amplitude of K3"),
    Variable::parameter(vr::A_K, "a_k", 0.2, "1", "Dither amplitude of k"),
    Variable::parameter(vr::W_K1, "w_K1", 7.5, "rad/s", "Dither frequency of K1"),
    Variable::parameter(vr::W_K2, "w_K2", 5.3, "rad/s", "Dither frequency of K2"),
    Variable::parameter(vr::W_K3, "w_K3", 5.1, "rad/s", "Dither frequency of K3"),
    Variable::parameter(vr::W_K, "w_k", 6.1, "rad/s", "Dither frequency of k"),
    Variable::parameter_boolean(
        vr::AMPLITUDE_SCHEDULE,
        "amplitude_schedule",
        true,
        "Paper's amplitude schedule: amplitudes x Q(1)/2 once Q <= Q(1)/2, x Q(1)/3 once Q <= Q(1)/3",
    ),
    Variable::parameter_boolean(
        vr::SAFEGUARD,
        "safeguard",
        true,
        "Never apply gains with a non-Hurwitz s^3 - K3 s^2 - K2 s - K1 or k <= 0; keep the last applied gains instead",
    ),
    Variable::parameter_integer(
        vr::MES_INTEGRATION,
        "mes_integration",
        1,
        "1: during a cycle integrate the MES with Q held at the last finished cycle's value (causal, default); \
         2: at a cycle end integrate over the finished cycle with its own Q",
    )
    .with_min(1.0)
    .with_max(2.0),
    Variable::parameter_integer(
        vr::U_DERIVATIVE,
        "u_derivative",
        1,
        "Output derivatives of u for the plant's input extrapolation: 1 quadratic through the voltage predicted along \
         the nominal closed loop over the next step (orders 1 and 2, default); 2 tangent along the nominal closed loop \
         (order 1); 3 backward difference of u over the last step (order 1)",
    )
    .with_min(1.0)
    .with_max(3.0),
    Variable::input(vr::X, "x", START_X, "m", "Measured armature position"),
    Variable::input(vr::V, "v", START_V, "m/s", "Measured armature velocity"),
    Variable::input(vr::ACC, "acc", START_ACC, "m/s2", "Measured armature acceleration"),
    Variable::input(vr::I, "i", START_I, "A", "Measured coil current"),
    Variable::input_integer(
        vr::CYCLE,
        "cycle",
        0,
        "Cycle counter: a doStep that sees a new value ends the cycle (cost, learning, new gains) and restarts the reference",
    ),
    Variable::output(vr::U, "u", "V", "Coil voltage of eq. example_u").depends_on(MEASURED),
    Variable::output(vr::K1, "K1", "1/s3", "Gain K1 in use this cycle"),
    Variable::output(vr::K2, "K2", "1/s2", "Gain K2 in use this cycle"),
    Variable::output(vr::K3, "K3", "1/s", "Gain K3 in use this cycle"),
    Variable::output(vr::K, "k", "1", "Robust gain k in use this cycle"),
    Variable::output(vr::Q, "Q", "1", "Cost of the last finished cycle, in the units set by cost_scale (0 before the first)"),
    Variable::output_integer(vr::ITERATION, "iteration", "Number of finished cycles"),
    Variable::output(vr::Z1, "z1", "m", "Position tracking error x - x_ref").depends_on(&[vr::X]),
    Variable::output(vr::Z2, "z2", "m/s", "Velocity tracking error v - v_ref").depends_on(&[vr::V]),
    Variable::output(vr::Z3, "z3", "m/s2", "Acceleration tracking error acc - a_ref").depends_on(&[vr::ACC]),
    Variable::output(vr::X_REF, "x_ref", "m", "Reference position"),
    Variable::output(vr::V_REF, "v_ref", "m/s", "Reference velocity"),
    Variable::output(vr::A_REF, "a_ref", "m/s2", "Reference acceleration"),
    Variable::output(vr::Q_FIRST, "Q_first", "1", "Q(1), the cost of the first finished cycle (0 before)"),
    Variable::output_boolean(vr::GAINS_REJECTED, "gains_rejected", "The safeguard refused this cycle's candidate gains"),
    Variable::output_integer(vr::REJECTIONS, "rejections", "Number of cycles whose candidate gains the safeguard refused"),
    Variable::output(vr::K1_CANDIDATE, "K1_candidate", "1/s3", "K1 proposed by the extremum seeking for this cycle"),
    Variable::output(vr::K2_CANDIDATE, "K2_candidate", "1/s2", "K2 proposed by the extremum seeking for this cycle"),
    Variable::output(vr::K3_CANDIDATE, "K3_candidate", "1/s", "K3 proposed by the extremum seeking for this cycle"),
    Variable::output(vr::K_CANDIDATE, "k_candidate", "1", "k proposed by the extremum seeking for this cycle"),
    Variable::output_integer(vr::AMPLITUDE_LEVEL, "amplitude_level", "Amplitude schedule: 0 initial, 1 x Q(1)/2, 2 x Q(1)/3"),
    Variable::parameter_integer(
        vr::LEARNER,
        "learner",
        1,
        "Learning law: 1 the paper's MES with its amplitude schedule (default); 2 per-cycle extremum seeking in \
         normalised coordinates theta = ln(K/K_nominal) on ln(Q/Q(1)); 3 window least squares with orthogonal +-1 \
         dithers and a trust-region step",
    )
    .with_min(1.0)
    .with_max(3.0),
    Variable::parameter(vr::THETA_MAX_K1, "theta_max_K1", 6.0, "1", "Learners 2, 3: upper bound of ln(K1/K1_nominal)"),
    Variable::parameter(vr::THETA_MAX_K2, "theta_max_K2", 7.0, "1", "Learners 2, 3: upper bound of ln(K2/K2_nominal)"),
    Variable::parameter(vr::THETA_MAX_K3, "theta_max_K3", 5.0, "1", "Learners 2, 3: upper bound of ln(K3/K3_nominal)"),
    Variable::parameter(
        vr::THETA_MAX_K,
        "theta_max_k",
        4.0,
        "1",
        "Learners 2, 3: upper bound of ln(k/k_nominal) (k up to 55; alone, k = 55 changes Q by 0.8 % in the paper's scenario, and sampled_margin limits it anyway)",
    ),
    Variable::parameter(vr::THETA_MIN, "theta_min", -2.0, "1", "Learners 2, 3: lower bound of every ln(gain/nominal)")
        .with_max(0.0),
    Variable::parameter(vr::ES_W_K1, "es_w_K1", 0.35, "1", "Learner 2 (rad per cycle): dither frequency of ln K1, per cycle"),
    Variable::parameter(vr::ES_W_K2, "es_w_K2", 1.15, "1", "Learner 2 (rad per cycle): dither frequency of ln K2, per cycle"),
    Variable::parameter(vr::ES_W_K3, "es_w_K3", 1.95, "1", "Learner 2 (rad per cycle): dither frequency of ln K3, per cycle"),
    Variable::parameter(vr::ES_W_K, "es_w_k", 2.75, "1", "Learner 2 (rad per cycle): dither frequency of ln k, per cycle"),
    Variable::parameter(vr::ES_AMPLITUDE, "es_amplitude", 0.8, "1", "Learner 2: dither amplitude a0 in ln(gain)")
        .with_min(0.0),
    Variable::parameter(
        vr::ES_AMPLITUDE_FLOOR,
        "es_amplitude_floor",
        0.3,
        "1",
        "Learner 2: the amplitude is a0 max(floor, min(1, sqrt(J))), J the low-passed Q/Q(1)",
    )
    .with_min(0.0),
    Variable::parameter(vr::ES_GAIN, "es_gain", 4.0, "1", "Learner 2: centre step per unit of demodulated high-passed ln(Q/Q(1))")
        .with_min(0.0),
    Variable::parameter(vr::ES_WASHOUT, "es_washout", 0.3, "1", "Learner 2: coefficient beta in (0, 1] of the washout high-pass filter on ln(Q/Q(1))"),
    Variable::parameter(
        vr::ES_FREQUENCY_MARGIN,
        "es_frequency_margin",
        0.3,
        "1",
        "Learner 2 (rad per cycle): refuse dither frequencies whose aliases, or sums/differences of two, come closer than this to a third",
    ),
    Variable::parameter_integer(vr::LS_WINDOW, "ls_window", 8, "Learner 3: number of past cycles in the least-squares gradient (5..64)")
        .with_min(5.0)
        .with_max(64.0),
    Variable::parameter(vr::LS_STEP, "ls_step", 2.0, "1", "Learner 3: initial trust radius in ln(gain)"),
    Variable::parameter(vr::LS_STEP_MAX, "ls_step_max", 4.0, "1", "Learner 3: largest trust radius in ln(gain)"),
    Variable::parameter(vr::LS_STEP_MIN, "ls_step_min", 0.02, "1", "Learner 3: smallest trust radius in ln(gain)"),
    Variable::parameter(
        vr::LS_GROW,
        "ls_grow",
        2.0,
        "1",
        "Learner 3: trust radius factor after a step that achieved at least half the decrease of ln Q its linear model predicted",
    ),
    Variable::parameter(
        vr::LS_SHRINK,
        "ls_shrink",
        0.5,
        "1",
        "Learner 3: trust radius factor after a step that achieved less than a tenth of the predicted decrease",
    ),
    Variable::parameter(vr::LS_DITHER, "ls_dither", 0.3, "1", "Learner 3: amplitude of the orthogonal +-1 dither in ln(gain)"),
    Variable::parameter(
        vr::LS_DITHER_FLOOR,
        "ls_dither_floor",
        0.1,
        "1",
        "Learner 3: the dither is ls_dither max(floor, min(1, sqrt(best Q/Q(1)))), at most the trust radius",
    ),
    Variable::parameter_boolean(
        vr::EXTERNAL_GAINS,
        "external_gains",
        false,
        "Gains set from outside: at initialization and at every cycle start apply K1_external..k_external (through \
         the safeguard); the learner does not learn",
    ),
    Variable::parameter(vr::K1_EXTERNAL, "K1_external", -500.0, "1/s3", "External K1 for the next cycle (external_gains)").tunable(),
    Variable::parameter(vr::K2_EXTERNAL, "K2_external", -125.0, "1/s2", "External K2 for the next cycle (external_gains)").tunable(),
    Variable::parameter(vr::K3_EXTERNAL, "K3_external", -26.0, "1/s", "External K3 for the next cycle (external_gains)").tunable(),
    Variable::parameter(vr::K_EXTERNAL, "k_external", 1.0, "1", "External k for the next cycle (external_gains)").tunable(),
    Variable::output(vr::K1_CENTRE, "K1_centre", "1/s3", "Learners 2, 3: dither-free centre of K1 (the learned gain); else K1"),
    Variable::output(vr::K2_CENTRE, "K2_centre", "1/s2", "Learners 2, 3: dither-free centre of K2; else K2"),
    Variable::output(vr::K3_CENTRE, "K3_centre", "1/s", "Learners 2, 3: dither-free centre of K3; else K3"),
    Variable::output(vr::K_CENTRE, "k_centre", "1", "Learners 2, 3: dither-free centre of k; else k"),
    Variable::parameter(
        vr::SAMPLED_MARGIN,
        "sampled_margin",
        0.5,
        "1",
        "Safeguard, sampled-data part: refuse gains whose fastest error pole (the robust term at its largest bound \
         along the reference) times the communication step h exceeds this; 0: Routh-Hurwitz only. Measured at \
         h = 1e-4 s: Q 15x worse at 1.9, the gap closes at 3.2",
    )
    .with_min(0.0),
    Variable::parameter_boolean(
        vr::LS_PROBE,
        "ls_probe",
        true,
        "Learner 3: run the second cycle at the centre of the theta box (one space-filling point) before the local search",
    ),
];

const DOCUMENTATION: &str = r#"
<h2>Controller</h2>
<p>The passive robust controller of Theorem 1 for the actuator (eq. example_u):</p>
<pre>
u   = -m(b+x)/i (v_s + k/m v + eta/m acc - R i^2/((b+x) m)) + m(b+x)/i dV/dz3 k d2
v_s = x_ref''' + K3 z3 + K2 z2 + K1 z1,  z = (x - x_ref, v - v_ref, acc - a_ref)
dV/dz3 = 2 (P z)_3,  P A + A' P = -I,  A = [0 1 0; 0 0 1; K1 K2 K3]   (eq. tildea_example)
d2  = delta_stiffness_max/m |v| + delta_damping_max/m |acc|
</pre>
<p>The reference is the 5th-order polynomial from 0 to <code>stroke</code> in
<code>cycle_time</code> with zero velocity and acceleration at both ends, held afterwards.</p>
<h2>Learning</h2>
<p>At the end of every cycle the cost Q is computed (terminal: C1 z1^2 + C2 z2^2 + C3 z3^2 with z
scaled by <code>cost_scale</code>, default 1000 so z is in mm, mm/s, mm/s^2; or the integral
cost). The extremum seeking of eq. partial_para_estimat, dx_j/dt = a_j sin(w_j t - pi/2) Q,
dhat_j = x_j + a_j sin(w_j t + pi/2), runs in FMU time with the sine integrated exactly, and the
gains of the next cycle are nominal + dhat sampled at the cycle start (eq. gains_update). With
<code>safeguard</code> on, gains that make s^3 - K3 s^2 - K2 s - K1 non-Hurwitz or k &lt;= 0 are
never applied: the last applied gains are kept, the output <code>gains_rejected</code> says so and
the candidate is in <code>K1_candidate</code>..<code>k_candidate</code>. Routh-Hurwitz is a
continuous-time test; the controller is sampled once per communication step h, so the safeguard
also refuses gains whose fastest error pole, with the robust term at its largest bound along the
reference (dz/dt = (A~ - e3 2 k d2 P_3) z), times h exceeds <code>sampled_margin</code> (default
0.5; at h = 1e-4 s Q is 15 times worse at 1.9 and the air gap closes at 3.2). This part needs h:
gains applied at initialization pass Routh-Hurwitz only, the first doStep logs (logEvents) if
they fail the sampled-data limit, and from the first cycle end on such gains are refused.</p>
<h2>Cycle events</h2>
<p>Run the loop plant first, then controller (Gauss-Seidel): at each communication point the
controller's doStep maps the plant outputs at the end of the step to the voltage at the end of
the step. When a doStep sees a new value of <code>cycle</code>, the controller takes the tracking
error of the last communication point before the reset as the cycle's end, computes Q, advances
the extremum seeking, installs the new gains, restarts its reference at the end of this step and
computes u from its current inputs (the plant's reset state). The plant resets at the end of the
step in which it sees the new cycle, so raise <code>cycle</code> on both FMUs for the step that ends
at the cycle boundary.</p>
<h2>Output derivatives</h2>
<p>fmi2GetRealOutputDerivatives gives du/dt and d2u/dt2 (orders 1 and 2) for the plant's input
extrapolation. By default (<code>u_derivative</code> = 1) they are the coefficients of the
quadratic through the voltage the controller predicts along its nominal closed loop at the
start, middle and end of the next step (assumed as long as the last one). They are computed
from the new cycle's state after a reset, so there is no spike across a reset. If the
prediction leaves the model's domain, the tangent derivative is used for that step.</p>
<h2>Other learners and external gains</h2>
<p><code>learner</code> = 1 is the paper's law (default). <code>learner</code> = 2 is a per-cycle
extremum seeking designed in cycles (dither frequencies in rad per cycle, checked for aliases,
sums and differences that collide; washout on Q; demodulation with the dither of the same cycle;
an amplitude that decays with Q) and <code>learner</code> = 3 a windowed least-squares gradient with
orthogonal +-1 dithers and a trust-region step (the radius follows the ratio of the achieved to
the predicted decrease of ln Q), after one probe of the centre of the box in its second cycle
(<code>ls_probe</code>); both work on theta = ln(K/K_nominal) inside a box
and on ln(Q/Q(1)), and report the dither-free centre in <code>K1_centre</code>..<code>k_centre</code>.
With <code>external_gains</code> true, the tunable parameters <code>K1_external</code>..
<code>k_external</code>, set between cycles, are the next cycle's gains (still through the
safeguard), so an external tuner can drive the FMU.</p>
<h2>Errors</h2>
<p>A non-finite input, an out-of-range parameter or an illegal call is refused with fmi2Error and a
logged reason; the instance is then in the Error state (fmi2SetFMUstate to an earlier state,
fmi2Reset or fmi2FreeInstance). If the control law is undefined at the inputs (coil current 0,
closed gap) or a cycle's cost is not finite, fmi2DoStep returns fmi2Discard, keeps the state of
the step start and reports fmi2Terminated.</p>
"#;

/// Horizon [s] of the prediction that gives the Taylor derivatives of u at initialization.
const TAYLOR_HORIZON: f64 = 1e-6;

/// The controller as the FMI layer sees it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Controller {
    learner: Option<Learner>,
    extrapolation: Extrapolation,
    last_cycle: i32,
    /// Time since the running cycle's reference started, accumulated step by step [s], so
    /// that every cycle sees the same reference times (no rounding of t − t_cycle_start).
    tau: f64,
    /// Tracking error at the last communication point.
    z_last: [f64; 3],
    /// ∫ of the integral cost's integrand over the running cycle so far, and its last sample.
    integral: f64,
    rate_last: f64,
    u: f64,
    /// (u̇, ü) at the last communication point.
    du: [f64; 2],
}

/// The settings of a run from the controller's parameter values.
pub fn settings_from(values: &Values) -> Result<Settings, String> {
    let r = |vr| values.r(vr);
    let plant = fmu_plant::physics::Params {
        mass: r(vr::MASS),
        coil_resistance: r(vr::COIL_RESISTANCE),
        damping: r(vr::DAMPING),
        spring_stiffness: r(vr::SPRING_STIFFNESS),
        spring_rest_position: r(vr::SPRING_REST_POSITION),
        coil_a: r(vr::COIL_A),
        coil_b: r(vr::COIL_B),
    };
    plant.validate()?;
    let model = NominalModel {
        plant,
        delta_stiffness_max: r(vr::DELTA_STIFFNESS_MAX),
        delta_damping_max: r(vr::DELTA_DAMPING_MAX),
    };
    if !(r(vr::CYCLE_TIME) > 0.0) {
        return Err(format!(
            "parameter cycle_time = {} s must be positive",
            r(vr::CYCLE_TIME)
        ));
    }
    let kind = CostKind::from_code(values.i(vr::COST_KIND)).ok_or_else(|| {
        format!(
            "parameter cost_kind = {} must be 1 (terminal) or 2 (integral)",
            values.i(vr::COST_KIND)
        )
    })?;
    let integration = Integration::from_code(values.i(vr::MES_INTEGRATION)).ok_or_else(|| {
        format!(
            "parameter mes_integration = {} must be 1 (held Q) or 2 (finished cycle)",
            values.i(vr::MES_INTEGRATION)
        )
    })?;
    let frequencies = [r(vr::W_K1), r(vr::W_K2), r(vr::W_K3), r(vr::W_K)];
    if let Some(w) = frequencies.iter().find(|w| !(**w > 0.0)) {
        return Err(format!(
            "dither frequencies must be positive, got {w} rad/s"
        ));
    }
    Ok(Settings {
        model,
        reference: Reference {
            stroke: r(vr::STROKE),
            cycle_time: r(vr::CYCLE_TIME),
        },
        nominal: Gains {
            k1: r(vr::K1_NOMINAL),
            k2: r(vr::K2_NOMINAL),
            k3: r(vr::K3_NOMINAL),
            k: r(vr::K_NOMINAL),
        },
        cost: Cost {
            kind,
            weights: [r(vr::C1), r(vr::C2), r(vr::C3)],
            control_weight: r(vr::C_U),
            scale: r(vr::COST_SCALE),
        },
        learning: values.b(vr::LEARNING),
        mes: MesParams {
            amplitudes: [r(vr::A_K1), r(vr::A_K2), r(vr::A_K3), r(vr::A_K)],
            frequencies,
            amplitude_schedule: values.b(vr::AMPLITUDE_SCHEDULE),
            integration,
        },
        safeguard: values.b(vr::SAFEGUARD),
        sampled_margin: r(vr::SAMPLED_MARGIN),
        tuner: tuner_settings(values)?,
    })
}

/// The issue-6 learners' settings from the parameter values.
fn tuner_settings(values: &Values) -> Result<TunerSettings, String> {
    let r = |vr| values.r(vr);
    let kind = LearnerKind::from_code(values.i(vr::LEARNER)).ok_or_else(|| {
        format!(
            "parameter learner = {} must be 1 (paper), 2 (per-cycle ES) or 3 (window least squares)",
            values.i(vr::LEARNER)
        )
    })?;
    let window = values.i(vr::LS_WINDOW);
    let settings = TunerSettings {
        kind,
        theta_min: [r(vr::THETA_MIN); 4],
        theta_max: [
            r(vr::THETA_MAX_K1),
            r(vr::THETA_MAX_K2),
            r(vr::THETA_MAX_K3),
            r(vr::THETA_MAX_K),
        ],
        cycle_es: CycleEsParams {
            frequencies: [
                r(vr::ES_W_K1),
                r(vr::ES_W_K2),
                r(vr::ES_W_K3),
                r(vr::ES_W_K),
            ],
            amplitude: r(vr::ES_AMPLITUDE),
            amplitude_floor: r(vr::ES_AMPLITUDE_FLOOR),
            gain: r(vr::ES_GAIN),
            washout: r(vr::ES_WASHOUT),
            margin: r(vr::ES_FREQUENCY_MARGIN),
        },
        window_ls: WindowLsParams {
            window: window.max(0) as u32,
            step: r(vr::LS_STEP),
            step_max: r(vr::LS_STEP_MAX),
            step_min: r(vr::LS_STEP_MIN),
            grow: r(vr::LS_GROW),
            shrink: r(vr::LS_SHRINK),
            dither: r(vr::LS_DITHER),
            dither_floor: r(vr::LS_DITHER_FLOOR),
            probe: values.b(vr::LS_PROBE),
        },
        external: values.b(vr::EXTERNAL_GAINS),
    };
    // Refuse bad learning parameters at initialization, with the reason.
    match kind {
        LearnerKind::CycleEs => settings.cycle_es.check()?,
        LearnerKind::WindowLs => settings.window_ls.check()?,
        LearnerKind::Paper => {}
    }
    Ok(settings)
}

fn external_gains(values: &Values) -> Gains {
    Gains {
        k1: values.r(vr::K1_EXTERNAL),
        k2: values.r(vr::K2_EXTERNAL),
        k3: values.r(vr::K3_EXTERNAL),
        k: values.r(vr::K_EXTERNAL),
    }
}

fn measurement(values: &Values) -> Measurement {
    Measurement {
        x: values.r(vr::X),
        v: values.r(vr::V),
        acc: values.r(vr::ACC),
        i: values.r(vr::I),
    }
}

impl Controller {
    fn learner(&self) -> &Learner {
        self.learner.as_ref().expect("initialized before use")
    }

    /// Voltage, tracking error and reference for inputs `y` at reference time `tau`.
    fn evaluate(
        &self,
        y: &Measurement,
        tau: f64,
    ) -> Result<(f64, RefPoint, nalgebra::Vector3<f64>), String> {
        let l = self.learner();
        let r = l.settings.reference.at(tau);
        let u = l.settings.model.control(y, &r, l.gains(), &l.p())?;
        if !u.is_finite() {
            return Err(format!("the control law gave u = {u}"));
        }
        Ok((u, r, law::tracking_error(y, &r)))
    }

    fn write_outputs(&self, values: &mut Values, r: &RefPoint) {
        let l = self.learner();
        let g = l.gains();
        let c = l.candidate();
        let centre = l.centre();
        for (vr, x) in [
            (vr::K1_CENTRE, centre.k1),
            (vr::K2_CENTRE, centre.k2),
            (vr::K3_CENTRE, centre.k3),
            (vr::K_CENTRE, centre.k),
            (vr::U, self.u),
            (vr::K1, g.k1),
            (vr::K2, g.k2),
            (vr::K3, g.k3),
            (vr::K, g.k),
            (vr::Q, l.q_last().unwrap_or(0.0)),
            (vr::Z1, self.z_last[0]),
            (vr::Z2, self.z_last[1]),
            (vr::Z3, self.z_last[2]),
            (vr::X_REF, r.x),
            (vr::V_REF, r.v),
            (vr::A_REF, r.a),
            (vr::Q_FIRST, l.q_first().unwrap_or(0.0)),
            (vr::K1_CANDIDATE, c.k1),
            (vr::K2_CANDIDATE, c.k2),
            (vr::K3_CANDIDATE, c.k3),
            (vr::K_CANDIDATE, c.k),
        ] {
            values.set_r(vr, x);
        }
        values.set_i(vr::ITERATION, l.iterations() as i32);
        values.set_i(vr::REJECTIONS, l.rejections() as i32);
        values.set_i(vr::AMPLITUDE_LEVEL, l.schedule_level() as i32);
        values.set_b(vr::GAINS_REJECTED, l.rejected());
    }

    /// (u̇, ü) for the coming step of length h (None: at initialization, h is not known yet).
    fn output_derivatives(
        &self,
        y: &Measurement,
        tau: f64,
        u: f64,
        h: Option<f64>,
        new_cycle: bool,
    ) -> Result<[f64; 2], String> {
        let l = self.learner();
        let p = l.p();
        let law = ClosedLoop {
            model: &l.settings.model,
            reference: &l.settings.reference,
            gains: l.gains(),
            p: &p,
        };
        match (self.extrapolation, h) {
            // If the prediction leaves the model's domain (e.g. closes the gap within the step),
            // fall back to the tangent rather than end the run.
            (Extrapolation::Predictive, Some(h)) => law
                .quadratic(tau, y, u, h)
                .or_else(|_| Ok([law.tangent(tau, y, u)?, 0.0])),
            // At initialization the master's step is not known yet: the quadratic over a short
            // horizon is the Taylor polynomial (u̇, ü) along the nominal closed loop.
            (Extrapolation::Predictive, None) => law.quadratic(tau, y, u, TAYLOR_HORIZON),
            (Extrapolation::BackwardDifference, Some(h)) if !new_cycle => {
                Ok([(u - self.u) / h, 0.0])
            }
            _ => Ok([law.tangent(tau, y, u)?, 0.0]),
        }
    }
    /// One step ending at `t_end` (see `Model::do_step`): end the cycle if `new_cycle`, then
    /// the voltage, the cost integrand and the output derivatives at `t_end`.
    fn advance(
        &mut self,
        values: &Values,
        cycle: i32,
        new_cycle: bool,
        t_end: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<RefPoint, StepError> {
        let y = measurement(values);
        if new_cycle {
            // The cycle ended at the last communication point before the reset.
            let z_last = self.z_last.into();
            let integral = self.integral;
            let l = self.learner.as_mut().expect("initialized");
            let q = match l.settings.cost.kind {
                CostKind::Terminal => l.settings.cost.quadratic(&z_last),
                CostKind::Integral => integral,
            };
            let outcome = l
                .finish_cycle(t_end, q, Some(h))
                .map_err(|e| StepError::Discard(format!("cycle {cycle}: {e}")))?;
            if log.events_enabled() {
                log.event(&format!(
                    "cycle {} -> {cycle} at t = {t_end}: Q = {q}; candidate gains {:?}; applied {:?}{}",
                    self.last_cycle,
                    outcome.candidate,
                    outcome.applied,
                    outcome.rejected.map(|w| format!(" (candidate refused: {w})")).unwrap_or_default()
                ));
            }
            if l.settings.tuner.external {
                if let Some(why) = l.apply_external(external_gains(values)) {
                    if log.events_enabled() {
                        log.event(&format!("cycle {cycle}: external gains refused: {why}"));
                    }
                }
            }
            self.last_cycle = cycle;
        }
        let tau = if new_cycle { 0.0 } else { self.tau + h };
        let (u, r, z) = self
            .evaluate(&y, tau)
            .map_err(|e| StepError::Discard(format!("control law at t = {t_end}: {e}")))?;
        let rate = self.learner().settings.cost.rate(&z, u);
        let du = self
            .output_derivatives(&y, tau, u, Some(h), new_cycle)
            .map_err(|e| {
                StepError::Discard(format!(
                    "derivatives of u at t = {t_end} along the nominal closed loop: {e}"
                ))
            })?;
        if !du.iter().all(|d| d.is_finite()) {
            return Err(StepError::Discard(format!(
                "output derivatives of u {du:?} at t = {t_end}"
            )));
        }
        // Nothing can fail from here on.
        let l = self.learner.as_mut().expect("initialized");
        if let Some(why) = l.observe_step(h) {
            if log.events_enabled() {
                log.event(&format!(
                    "the gains applied at initialization {:?} fail the safeguard's sampled-data limit at h = {h}: {why}; they stay for the first cycle",
                    l.gains()
                ));
            }
        }
        self.integral = if new_cycle {
            0.0
        } else {
            self.integral + 0.5 * (self.rate_last + rate) * h
        };
        self.rate_last = rate;
        self.tau = tau;
        self.u = u;
        self.du = du;
        self.z_last = z.into();
        Ok(r)
    }
}

impl Model for Controller {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "mes_controller",
        model_name: "mes_controller",
        description: "Robust input-output linearizing controller of the electromagnetic actuator with gains auto-tuned \
                      cycle after cycle by multi-parametric extremum seeking (Benosman, CDC 2015)",
        author: "MES auto-tuning project",
        version: env!("CARGO_PKG_VERSION"),
        variables: VARIABLES,
        capabilities: Capabilities { can_interpolate_inputs: false, max_output_derivative_order: 2 },
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, tolerance: 1e-10, step_size: 1e-5 },
        extra_log_categories: &[],
        documentation_html: DOCUMENTATION,
    };

    fn new(values: &Values) -> Self {
        Controller {
            learner: None,
            extrapolation: Extrapolation::Predictive,
            last_cycle: values.i(vr::CYCLE),
            tau: 0.0,
            z_last: [0.0; 3],
            integral: 0.0,
            rate_last: 0.0,
            u: 0.0,
            du: [0.0; 2],
        }
    }

    fn initialize(&mut self, values: &mut Values, start_time: f64) -> Result<(), String> {
        let settings = settings_from(values)?;
        self.extrapolation = Extrapolation::from_code(values.i(vr::U_DERIVATIVE)).ok_or_else(|| {
            format!(
                "parameter u_derivative = {} must be 1 (predictive), 2 (tangent) or 3 (backward difference)",
                values.i(vr::U_DERIVATIVE)
            )
        })?;
        let mut learner = Learner::new(settings, start_time)?;
        if settings.tuner.external {
            learner.apply_external(external_gains(values));
        }
        self.learner = Some(learner);
        self.last_cycle = values.i(vr::CYCLE);
        self.tau = 0.0;
        self.integral = 0.0;
        let y = measurement(values);
        let (u, r, z) = self
            .evaluate(&y, 0.0)
            .map_err(|e| format!("at the initial inputs {y:?}: {e}"))?;
        self.u = u;
        self.z_last = z.into();
        self.rate_last = self.learner().settings.cost.rate(&z, u);
        self.du = self.output_derivatives(&y, 0.0, u, None, false)?;
        self.write_outputs(values, &r);
        Ok(())
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        _inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let cycle = values.i(vr::CYCLE);
        let new_cycle = cycle != self.last_cycle;
        // A cycle end changes the learner: keep a copy (plain data, once a cycle) to undo it if
        // the step fails. Any other step computes everything before it changes anything.
        let backup = new_cycle.then(|| self.clone());
        match self.advance(values, cycle, new_cycle, t + h, h, log) {
            Ok(r) => {
                self.write_outputs(values, &r);
                Ok(())
            }
            Err(e) => {
                if let Some(b) = backup {
                    *self = b;
                }
                Err(e)
            }
        }
    }

    fn output_derivative(
        &self,
        _values: &Values,
        vr: fmi2_slave::Vr,
        order: u32,
    ) -> Result<f64, String> {
        match (vr, order) {
            (vr::U, 1 | 2) => Ok(self.du[order as usize - 1]),
            _ => Err(format!(
                "only the derivatives of u are provided, not of value reference {vr}"
            )),
        }
    }
}
