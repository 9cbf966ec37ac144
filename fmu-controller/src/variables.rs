//! The controller FMU's variables, grouped by role: the parameters (the nominal model, the
//! reference, the gains and the cost, the learning laws, the safeguard, the interface to the
//! master), then the inputs, then the outputs. Value references are the rows' positions
//! (renumbered once, in this order, when the table took this shape); a new parameter is one
//! row here plus the field of [`crate::settings::Settings`] that uses it.

use fmi2_slave::Variable;
use fmu_plant::physical::{self, Of::NominalModel as OF};

const MEASURED: &[fmi2_slave::Vr] = &[vr::X, vr::V, vr::ACC, vr::I];

fmi2_slave::variables! {
    /// The controller's parameters, as the master set them (decoded and checked into
    /// [`crate::settings::Settings`]).
    parameters Parameters {
        // --- The nominal model: the plant's equations with the plant's own parameter rows.
        MASS mass: Real = physical::mass(VR, OF);
        COIL_RESISTANCE coil_resistance: Real = physical::coil_resistance(VR, OF);
        DAMPING damping: Real = physical::damping(VR, OF);
        SPRING_STIFFNESS spring_stiffness: Real = physical::spring_stiffness(VR, OF);
        SPRING_REST_POSITION spring_rest_position: Real = physical::spring_rest_position(VR, OF);
        COIL_A coil_a: Real = physical::coil_a(VR, OF);
        COIL_B coil_b: Real = physical::coil_b(VR, OF);
        DELTA_STIFFNESS_MAX delta_stiffness_max: Real = Variable::parameter(VR, "delta_stiffness_max", 0.0, "N/m", "Bound on |true - nominal stiffness|, in the uncertainty bound d2")
            .with_min(0.0);
        DELTA_DAMPING_MAX delta_damping_max: Real = Variable::parameter(VR, "delta_damping_max", 0.0, "kg/s", "Bound on |true - nominal damping|, in the uncertainty bound d2")
            .with_min(0.0);

        // --- The reference motion (one cycle).
        CYCLE_TIME cycle_time: Real = Variable::parameter(
            VR,
            "cycle_time",
            1.0,
            "s",
            "Duration t_f of the reference motion (one cycle), 1 ms to 1e4 s: the reference's jerk and the voltage grow \
             as 1/t_f^3 (about 620 V at 1 ms with the default stroke)",
        )
        .with_min(1e-3)
        .with_max(1e4);
        STROKE stroke: Real = Variable::parameter(VR, "stroke", 5e-4, "m", "Final position x_f of the reference");

        // --- The control law's gains (eq. example_u) and the cost of a cycle.
        K1_NOMINAL k1_nominal: Real = Variable::parameter(VR, "K1_nominal", -500.0, "1/s3", "Nominal gain K1 (on z1)");
        K2_NOMINAL k2_nominal: Real = Variable::parameter(VR, "K2_nominal", -125.0, "1/s2", "Nominal gain K2 (on z2)");
        K3_NOMINAL k3_nominal: Real = Variable::parameter(VR, "K3_nominal", -26.0, "1/s", "Nominal gain K3 (on z3)");
        K_NOMINAL k_nominal: Real = Variable::parameter(VR, "k_nominal", 1.0, "1", "Nominal robust (Lyapunov reconstruction) gain k > 0");
        C1 c1: Real = Variable::parameter(VR, "C1", 500.0, "1", "Cost weight on z1 (scaled by cost_scale)").with_min(0.0);
        C2 c2: Real = Variable::parameter(VR, "C2", 500.0, "1", "Cost weight on z2 (scaled by cost_scale)").with_min(0.0);
        C3 c3: Real = Variable::parameter(VR, "C3", 10.0, "1", "Cost weight on z3 (scaled by cost_scale)").with_min(0.0);
        COST_SCALE cost_scale: Real = Variable::parameter(
            VR,
            "cost_scale",
            1000.0,
            "1",
            "Factor applied to z before weighting: 1000 means z in mm, mm/s, mm/s2, the units the paper's weights imply",
        )
        .with_min(0.0);
        COST_KIND cost_kind: Integer = Variable::parameter_integer(
            VR,
            "cost_kind",
            1,
            "1: terminal cost C1 z1^2 + C2 z2^2 + C3 z3^2 at the cycle end (eq. cost_function_example); \
             2: integral over the cycle of the same plus C_u u^2 (eq. cost_function2)",
        )
        .with_min(1.0)
        .with_max(2.0);
        C_U c_u: Real = Variable::parameter(VR, "C_u", 0.0, "1/V2", "Weight of u^2 in the integral cost (cost_kind = 2)").with_min(0.0);

        // --- Learning: which law.
        LEARNING learning: Boolean = Variable::parameter_boolean(VR, "learning", true, "Auto-tune the gains; false: the passive controller");
        LEARNER learner: Integer = Variable::parameter_integer(
            VR,
            "learner",
            1,
            "Learning law: 1 the paper's MES with its amplitude schedule (default); 2 per-cycle extremum seeking in \
             normalised coordinates theta = ln(K/K_nominal) on ln(Q/Q(1)); 3 window least squares with orthogonal +-1 \
             dithers and a trust-region step",
        )
        .with_min(1.0)
        .with_max(3.0);
        EXTERNAL_GAINS external_gains: Boolean = Variable::parameter_boolean(
            VR,
            "external_gains",
            false,
            "Gains set from outside: at initialization and at every cycle start apply K1_external..k_external (through \
             the safeguard); the learner does not learn",
        );
        K1_EXTERNAL k1_external: Real = Variable::parameter(VR, "K1_external", -500.0, "1/s3", "External K1 for the next cycle (external_gains)").tunable();
        K2_EXTERNAL k2_external: Real = Variable::parameter(VR, "K2_external", -125.0, "1/s2", "External K2 for the next cycle (external_gains)").tunable();
        K3_EXTERNAL k3_external: Real = Variable::parameter(VR, "K3_external", -26.0, "1/s", "External K3 for the next cycle (external_gains)").tunable();
        K_EXTERNAL k_external: Real = Variable::parameter(VR, "k_external", 1.0, "1", "External k for the next cycle (external_gains)").tunable();

        // --- Learner 1, the paper's law (eq. partial_para_estimat).
        A_K1 a_k1: Real = Variable::parameter(VR, "a_K1", 200.0, "1/s3", "Learner 1: dither amplitude of K1");
        A_K2 a_k2: Real = Variable::parameter(VR, "a_K2", 120.0, "1/s2", "Learner 1: dither amplitude of K2");
        A_K3 a_k3: Real = Variable::parameter(VR, "a_K3", 20.0, "1/s", "Learner 1: dither amplitude of K3");
        A_K a_k: Real = Variable::parameter(VR, "a_k", 0.2, "1", "Learner 1: dither amplitude of k");
        W_K1 w_k1: Real = Variable::parameter(VR, "w_K1", 7.5, "rad/s", "Learner 1: dither frequency of K1");
        W_K2 w_k2: Real = Variable::parameter(VR, "w_K2", 5.3, "rad/s", "Learner 1: dither frequency of K2");
        W_K3 w_k3: Real = Variable::parameter(VR, "w_K3", 5.1, "rad/s", "Learner 1: dither frequency of K3");
        W_K w_k: Real = Variable::parameter(VR, "w_k", 6.1, "rad/s", "Learner 1: dither frequency of k");
        AMPLITUDE_SCHEDULE amplitude_schedule: Boolean = Variable::parameter_boolean(
            VR,
            "amplitude_schedule",
            true,
            "Learner 1: the paper's amplitude schedule, amplitudes x Q(1)/2 once Q <= Q(1)/2, x Q(1)/3 once Q <= Q(1)/3",
        );
        AMPLITUDE_SCHEDULE_MODE amplitude_schedule_mode: Integer = Variable::parameter_integer(
            VR,
            "amplitude_schedule_mode",
            1,
            "Learner 1's schedule factors: 1 the paper's formula, a Q(1)/2 then a Q(1)/3 (default; a reduction only if \
             Q(1) < 2, the printed a_K3 = 2 Q(1)/3 read as 20 Q(1)/3); 2 a/2 then a/3 whatever the units of Q (a \
             deviation: what the paper's text says the schedule does)",
        )
        .with_min(1.0)
        .with_max(2.0);
        MES_INTEGRATION mes_integration: Integer = Variable::parameter_integer(
            VR,
            "mes_integration",
            1,
            "Learner 1: 1 during a cycle integrate the MES with Q held at the last finished cycle's value (causal, \
             default); 2 at a cycle end integrate over the finished cycle with its own Q",
        )
        .with_min(1.0)
        .with_max(2.0);

        // --- Learners 2 and 3: the box in theta = ln(gain / nominal).
        THETA_MIN theta_min: Real = Variable::parameter(VR, "theta_min", -2.0, "1", "Learners 2, 3: lower bound of every ln(gain/nominal)")
            .with_max(0.0);
        THETA_MAX_K1 theta_max_k1: Real = Variable::parameter(VR, "theta_max_K1", 6.0, "1", "Learners 2, 3: upper bound of ln(K1/K1_nominal)");
        THETA_MAX_K2 theta_max_k2: Real = Variable::parameter(VR, "theta_max_K2", 7.0, "1", "Learners 2, 3: upper bound of ln(K2/K2_nominal)");
        THETA_MAX_K3 theta_max_k3: Real = Variable::parameter(VR, "theta_max_K3", 5.0, "1", "Learners 2, 3: upper bound of ln(K3/K3_nominal)");
        THETA_MAX_K theta_max_k: Real = Variable::parameter(VR, "theta_max_k", 4.0, "1", "Learners 2, 3: upper bound of ln(k/k_nominal)");

        // --- Learner 2: per-cycle extremum seeking.
        ES_W_K1 es_w_k1: Real = Variable::parameter(VR, "es_w_K1", 0.35, "1", "Learner 2: dither frequency of ln K1, in rad per cycle");
        ES_W_K2 es_w_k2: Real = Variable::parameter(VR, "es_w_K2", 1.15, "1", "Learner 2: dither frequency of ln K2, in rad per cycle");
        ES_W_K3 es_w_k3: Real = Variable::parameter(VR, "es_w_K3", 1.95, "1", "Learner 2: dither frequency of ln K3, in rad per cycle");
        ES_W_K es_w_k: Real = Variable::parameter(VR, "es_w_k", 2.75, "1", "Learner 2: dither frequency of ln k, in rad per cycle");
        ES_AMPLITUDE es_amplitude: Real = Variable::parameter(VR, "es_amplitude", 0.8, "1", "Learner 2: dither amplitude a0 in ln(gain)")
            .with_min(0.0);
        ES_AMPLITUDE_FLOOR es_amplitude_floor: Real = Variable::parameter(
            VR,
            "es_amplitude_floor",
            0.3,
            "1",
            "Learner 2: the amplitude is a0 max(floor, min(1, sqrt(J))), J the low-passed Q/Q(1)",
        )
        .with_min(0.0);
        ES_GAIN es_gain: Real = Variable::parameter(VR, "es_gain", 4.0, "1", "Learner 2: centre step per unit of demodulated high-passed ln(Q/Q(1))")
            .with_min(0.0);
        ES_WASHOUT es_washout: Real = Variable::parameter(VR, "es_washout", 0.3, "1", "Learner 2: coefficient beta in (0, 1] of the washout high-pass filter on ln(Q/Q(1))");
        ES_FREQUENCY_MARGIN es_frequency_margin: Real = Variable::parameter(
            VR,
            "es_frequency_margin",
            0.3,
            "1",
            "Learner 2: refuse dither frequencies whose aliases, or sums/differences of two, come closer than this to a third (rad per cycle)",
        );

        // --- Learner 3: window least squares with a trust region.
        LS_WINDOW ls_window: Integer = Variable::parameter_integer(VR, "ls_window", 8, "Learner 3: number of past cycles in the least-squares gradient (5..64)")
            .with_min(5.0)
            .with_max(64.0);
        LS_STEP ls_step: Real = Variable::parameter(VR, "ls_step", 2.0, "1", "Learner 3: initial trust radius in ln(gain)");
        LS_STEP_MAX ls_step_max: Real = Variable::parameter(VR, "ls_step_max", 4.0, "1", "Learner 3: largest trust radius in ln(gain)");
        LS_STEP_MIN ls_step_min: Real = Variable::parameter(VR, "ls_step_min", 0.02, "1", "Learner 3: smallest trust radius in ln(gain)");
        LS_GROW ls_grow: Real = Variable::parameter(
            VR,
            "ls_grow",
            2.0,
            "1",
            "Learner 3: trust radius factor after a step that achieved at least half the decrease of ln Q its linear model predicted",
        );
        LS_SHRINK ls_shrink: Real = Variable::parameter(
            VR,
            "ls_shrink",
            0.5,
            "1",
            "Learner 3: trust radius factor after a step that achieved less than a tenth of the predicted decrease",
        );
        // 0.15, not 0.3: on the integral cost the best Q stays near Q(1), so the dither barely
        // decays and its cycles count against the regret; measured on the learner benchmark's 7
        // tuned scenarios (docs/results.md, the regret): median cycles to regret 0.01 16 -> 8
        // (0.1: 9, 0.2: 8), terminal cost's cycles to 0.1 Q(1) unchanged (2 / 3).
        LS_DITHER ls_dither: Real = Variable::parameter(VR, "ls_dither", 0.15, "1", "Learner 3: amplitude of the orthogonal +-1 dither in ln(gain)");
        LS_DITHER_FLOOR ls_dither_floor: Real = Variable::parameter(
            VR,
            "ls_dither_floor",
            0.1,
            "1",
            "Learner 3: the dither is ls_dither max(floor, min(1, sqrt(best Q/Q(1)))), at most the trust radius",
        );
        LS_PROBE ls_probe: Boolean = Variable::parameter_boolean(
            VR,
            "ls_probe",
            true,
            "Learner 3: run the second cycle at the centre of the theta box (one space-filling point) before the local search",
        );

        // --- The safeguard.
        SAFEGUARD safeguard: Boolean = Variable::parameter_boolean(
            VR,
            "safeguard",
            true,
            "Never apply gains with a non-Hurwitz s^3 - K3 s^2 - K2 s - K1, k <= 0, beyond sampled_margin or outside the envelope; safeguard_mode says what is applied instead",
        );
        SAMPLED_MARGIN sampled_margin: Real = Variable::parameter(
            VR,
            "sampled_margin",
            0.5,
            "1",
            "Safeguard, sampled-data part: refuse gains whose fastest error pole (the robust term at its largest bound \
             along the reference) times the communication step h exceeds this; 0: Routh-Hurwitz only",
        )
        .with_min(0.0);
        SAFEGUARD_MODE safeguard_mode: Integer = Variable::parameter_integer(
            VR,
            "safeguard_mode",
            3,
            "What the safeguard applies instead of a refused candidate: 1 the last applied gains (they and Q then stay \
             until a candidate passes); 2 the candidate's dither shrunk toward the learner's centre until it \
             passes (else the segment from the nominal gains, else from the last applied ones), so that the gains keep \
             moving with the dither; 3 as 2, and first a centre that has left the set of gains that pass is pulled back inside \
             (anti-windup of the paper's integrator states: the furthest point that passes from the nominal gains toward \
             it, backed off by a tenth, its k and the candidate's at least a tenth of the nominal k; the default); \
             gains_fraction says how far",
        )
        .with_min(1.0)
        .with_max(3.0);
        ENVELOPE envelope: Boolean = Variable::parameter_boolean(
            VR,
            "envelope",
            true,
            "Safeguard, physical part: a candidate's cycle predicted with the nominal model from the reset state must keep \
             the gap b + x above gap_margin and |i| below current_max at the plants of a grid over the uncertainty bounds \
             (the corners and points between along delta_stiffness) where the gains in force keep it",
        );
        GAP_MARGIN gap_margin: Real = Variable::parameter(
            VR,
            "gap_margin",
            1e-5,
            "m",
            "Safeguard envelope: the smallest air gap b + x a predicted cycle may reach",
        )
        .with_min(0.0);
        CURRENT_MAX current_max: Real = Variable::parameter(
            VR,
            "current_max",
            20.0,
            "A",
            "Safeguard envelope: the largest coil current a predicted cycle may reach",
        )
        .with_min(0.0);
        COST_BOUND cost_bound: Real = Variable::parameter(
            VR,
            "cost_bound",
            2.0,
            "1",
            "Safeguard envelope, cost part: a candidate's cycle predicted at each plant of the envelope may cost (cost_kind's Q) \
             at most cost_bound times what the best finished cycle's gains (min(Q(1), best Q so far)) are predicted to cost \
             there (at least 1 % of their measured Q); 0: off, else >= 1",
        )
        .with_min(0.0);

        // --- The interface to the master: how it passes u to the plant.
        COUPLING coupling: Integer = Variable::parameter_integer(
            VR,
            "coupling",
            4,
            "What the master does with u: 4 automatic (default): u held, output derivatives 0, the master's order \
             (Jacobi or plant first) told by the inputs of the first doSteps, for fixed-step masters of either order \
             with or without input derivatives and an initial exchange; 1 plant first, u's output derivatives \
             forwarded to the plant's input derivatives (the project's masters; more accurate at long steps); 2 \
             Jacobi with u held over the step (libcosim, Ecos, fmpy's simulate_ssp); 3 plant first with u held",
        )
        .with_min(1.0)
        .with_max(4.0);
        U_DERIVATIVE u_derivative: Integer = Variable::parameter_integer(
            VR,
            "u_derivative",
            1,
            "With coupling 1, the output derivatives of u for the plant's input extrapolation: 1 quadratic through the \
             voltage predicted along the nominal closed loop over the next step (orders 1 and 2, default); 2 tangent \
             along the nominal closed loop (order 1); 3 backward difference of u over the last step (order 1)",
        )
        .with_min(1.0)
        .with_max(3.0);
    }
    others {
        // --- Inputs: the plant's outputs (start values: the plant's reset state with its
        // defaults, so that the controller alone initializes to a defined voltage) and the cycle.
        X = Variable::input(VR, "x", fmu_plant::START.x, "m", "Measured armature position");
        V = Variable::input(VR, "v", fmu_plant::START.v, "m/s", "Measured armature velocity");
        ACC = Variable::input(VR, "acc", fmu_plant::START_ACC, "m/s2", "Measured armature acceleration");
        I = Variable::input(VR, "i", fmu_plant::START.i, "A", "Measured coil current");
        CYCLE = Variable::input_integer(VR, "cycle", 0, fmu_plant::cycle_reset_rule!());

        // --- Outputs: the voltage, the gains in force and what the learning did.
        U = Variable::output(
            VR,
            "u",
            "V",
            "Coil voltage of eq. example_u, within +-10 kV: initialization that gives a voltage beyond (parameters the \
             loop cannot follow, e.g. a huge stroke) is refused with fmi2Error, a step that does is warned about",
        )
        .depends_on(MEASURED)
        .with_min(-1e4)
        .with_max(1e4);
        K1 = Variable::output(VR, "K1", "1/s3", "Gain K1 in use this cycle");
        K2 = Variable::output(VR, "K2", "1/s2", "Gain K2 in use this cycle");
        K3 = Variable::output(VR, "K3", "1/s", "Gain K3 in use this cycle");
        K = Variable::output(VR, "k", "1", "Robust gain k in use this cycle");
        GAINS_ADMISSIBLE = Variable::output_boolean(
            VR,
            "gains_admissible",
            "The gains in use satisfy Theorem 1 (Hurwitz error polynomial, k > 0), whether or not the safeguard is on",
        );
        Q = Variable::output(VR, "Q", "1", "Cost of the last finished cycle, in the units set by cost_scale (0 before the first)");
        Q_FIRST = Variable::output(VR, "Q_first", "1", "Q(1), the cost of the first finished cycle (0 before)");
        ITERATION = Variable::output_integer(VR, "iteration", "Number of finished cycles");
        Z1 = Variable::output(VR, "z1", "m", "Position tracking error x - x_ref").depends_on(&[vr::X]);
        Z2 = Variable::output(VR, "z2", "m/s", "Velocity tracking error v - v_ref").depends_on(&[vr::V]);
        Z3 = Variable::output(VR, "z3", "m/s2", "Acceleration tracking error acc - a_ref").depends_on(&[vr::ACC]);
        X_REF = Variable::output(VR, "x_ref", "m", "Reference position");
        V_REF = Variable::output(VR, "v_ref", "m/s", "Reference velocity");
        A_REF = Variable::output(VR, "a_ref", "m/s2", "Reference acceleration");
        K1_CANDIDATE = Variable::output(VR, "K1_candidate", "1/s3", "K1 the learner proposed for this cycle");
        K2_CANDIDATE = Variable::output(VR, "K2_candidate", "1/s2", "K2 the learner proposed for this cycle");
        K3_CANDIDATE = Variable::output(VR, "K3_candidate", "1/s", "K3 the learner proposed for this cycle");
        K_CANDIDATE = Variable::output(VR, "k_candidate", "1", "k the learner proposed for this cycle");
        GAINS_REJECTED = Variable::output_boolean(VR, "gains_rejected", "The safeguard refused this cycle's candidate gains");
        REJECTIONS = Variable::output_integer(VR, "rejections", "Number of cycles whose candidate gains the safeguard refused");
        GAINS_FRACTION = Variable::output(
            VR,
            "gains_fraction",
            "1",
            "How far toward this cycle's candidate the gains in use are: 1 the candidate itself, 0 the last applied gains \
             kept (safeguard_mode 1 or no point passes), in between the projected point",
        );
        AMPLITUDE_LEVEL = Variable::output_integer(VR, "amplitude_level", "Learner 1's amplitude schedule: 0 initial, 1 x Q(1)/2, 2 x Q(1)/3");
        K1_CENTRE = Variable::output(VR, "K1_centre", "1/s3", "Dither-free centre of K1, the learned gain (learner 1: nominal + its integrator state; 2, 3: the centre); else K1");
        K2_CENTRE = Variable::output(VR, "K2_centre", "1/s2", "Dither-free centre of K2 (learner 1: nominal + its integrator state; 2, 3: the centre); else K2");
        K3_CENTRE = Variable::output(VR, "K3_centre", "1/s", "Dither-free centre of K3 (learner 1: nominal + its integrator state; 2, 3: the centre); else K3");
        K_CENTRE = Variable::output(VR, "k_centre", "1", "Dither-free centre of k (learner 1: nominal + its integrator state; 2, 3: the centre); else k");

        // --- Model Exchange (last, so that the value references above stay as they were): the
        // integral cost of the running cycle as a continuous state and its derivative.
        COST_INTEGRAL = Variable::local(
            VR,
            "cost_integral",
            "1",
            "Integral cost of the running cycle so far (eq. cost_function2; a continuous state in Model Exchange, the \
             trapezoid over the communication steps in Co-Simulation); 0 with cost_kind = 1",
        )
        .initially_depends_on(&[]);
        DER_COST_INTEGRAL = Variable::local(
            VR,
            "der(cost_integral)",
            "1/s",
            "Time derivative of cost_integral: the integrand C1 z1^2 + C2 z2^2 + C3 z3^2 + C_u u^2 (errors scaled by \
             cost_scale) with cost_kind = 2, 0 with cost_kind = 1",
        )
        .derivative_of(vr::COST_INTEGRAL)
        .depends_on(MEASURED);
    }
}

/// The nominal model's physical parameters in this table.
pub const PHYSICAL: physical::Vrs = [
    vr::MASS,
    vr::COIL_RESISTANCE,
    vr::DAMPING,
    vr::SPRING_STIFFNESS,
    vr::SPRING_REST_POSITION,
    vr::COIL_A,
    vr::COIL_B,
];

/// The start values of the inputs x, v, acc, i (the default plant's initial outputs).
pub fn start_inputs() -> crate::law::Measurement {
    crate::law::Measurement {
        x: fmu_plant::START.x,
        v: fmu_plant::START.v,
        acc: fmu_plant::START_ACC,
        i: fmu_plant::START.i,
    }
}
