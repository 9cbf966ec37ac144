//! The electromagnetic actuator FMU (`em_actuator`): the variable table and the equations.
//! The C ABI comes from the shared `fmi2-slave` layer, instantiated in `fmu-plant/cdylib`.

// `!(x > 0.0)` and `!(q <= bound)` are how a NaN is refused along with the values out of range
// (every comparison with a NaN is false); `partial_cmp` would hide that.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod adaptive;
pub mod physics;
pub mod rk4;

use fmi2_slave::{
    Capabilities, Clock, DefaultExperiment, EventInfo, EventLog, InputPolynomial, Model,
    ModelExchange, ModelInfo, Num, StepError, Values, Variable, Vr,
};
use serde::{Deserialize, Serialize};

use physics::{Params, State};

/// The physical parameters of eq. `nonlin_model` as FMU variables, shared by the plant (the
/// true plant, before its uncertainty `delta_*`) and the controller (its nominal model): the
/// same names, units, ranges and defaults (the paper's Table 1, [`Params::PAPER`]) in both
/// FMUs.
pub mod physical {
    use fmi2_slave::{Values, Variable, Vr};

    use crate::physics::Params;

    /// Which FMU a row is for: the description says whose parameter it is.
    #[derive(Clone, Copy)]
    pub enum Of {
        Plant,
        NominalModel,
    }

    impl Of {
        const fn pick(self, plant: &'static str, nominal: &'static str) -> &'static str {
            match self {
                Of::Plant => plant,
                Of::NominalModel => nominal,
            }
        }
    }

    const P: Params = Params::PAPER;

    pub const fn mass(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "mass",
            P.mass,
            "kg",
            of.pick("Armature mass m", "Armature mass m of the nominal model"),
        )
        .with_min(0.0)
    }
    pub const fn coil_resistance(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "coil_resistance",
            P.coil_resistance,
            "Ohm",
            of.pick(
                "Coil resistance R",
                "Coil resistance R of the nominal model",
            ),
        )
        .with_min(0.0)
    }
    pub const fn damping(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "damping",
            P.damping,
            "kg/s",
            of.pick(
                "Nominal damping coefficient eta (the true one adds delta_damping)",
                "Damping coefficient eta of the nominal model",
            ),
        )
    }
    pub const fn spring_stiffness(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "spring_stiffness",
            P.spring_stiffness,
            "N/m",
            of.pick(
                "Nominal spring stiffness k, 158 N/mm (the true one adds delta_stiffness)",
                "Spring stiffness k of the nominal model, 158 N/mm",
            ),
        )
    }
    pub const fn spring_rest_position(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "spring_rest_position",
            P.spring_rest_position,
            "m",
            of.pick(
                "Rest position x0 of the spring",
                "Rest position x0 of the spring in the nominal model",
            ),
        )
    }
    pub const fn coil_a(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "coil_a",
            P.coil_a,
            "N.m2/A2",
            of.pick(
                "Coil constant a (inductance L = a/(b+x))",
                "Coil constant a of the nominal model",
            ),
        )
        .with_min(0.0)
    }
    pub const fn coil_b(vr: Vr, of: Of) -> Variable {
        Variable::parameter(
            vr,
            "coil_b",
            P.coil_b,
            "m",
            of.pick(
                "Coil constant b (magnetic gap offset)",
                "Coil constant b of the nominal model",
            ),
        )
        .with_min(0.0)
    }

    /// The value references of the seven rows above in one FMU, in this order.
    pub type Vrs = [Vr; 7];

    /// The physical parameters' values in `values`.
    pub fn params(values: &Values, vrs: &Vrs) -> Params {
        let r = |k: usize| values.r(vrs[k]);
        Params {
            mass: r(0),
            coil_resistance: r(1),
            damping: r(2),
            spring_stiffness: r(3),
            spring_rest_position: r(4),
            coil_a: r(5),
            coil_b: r(6),
        }
    }
}

use physical::Of::Plant as OF;

/// Default bound on the substep of the fixed-step RK4 (integrator 2) [s]: a communication step of 1e-5 s is two
/// substeps (the single-step accuracy of this choice is tested in tests/physics.rs).
pub const DEFAULT_MAX_SUBSTEP: f64 = 5e-6;

/// Default bound on the substeps of one doStep: 1 s of communication step with the fixed-step
/// RK4 at its default substep; with the adaptive integrator 100 s of smooth motion, or a few
/// tens of milliseconds of work in the worst case (2.4e6 evaluations of the right-hand side).
pub const DEFAULT_MAX_SUBSTEPS: i32 = 200_000;

/// The declared maximum of `max_substeps`: the work of one doStep is bounded by the declared
/// ranges alone. Measured worst case at this limit (tests/work_bound.rs, the benchmark, and
/// docs/design.md): under a second for either integrator.
pub const MAX_SUBSTEPS_LIMIT: i32 = 1_000_000;

/// The plant's reset state with the default parameters: x_start, v_start, the current that
/// holds the true (= nominal, by default) spring there, and the acceleration at that state.
pub const START: State = State {
    x: 1e-5,
    v: 1e-4,
    i: Params::PAPER.holding_current_const(1e-5),
};
pub const START_ACC: f64 = Params::PAPER.acceleration_const(&START);

fmi2_slave::variables! {
    /// The plant's parameters, as the master set them.
    parameters Parameters {
        MASS mass: Real = physical::mass(VR, OF);
        COIL_RESISTANCE coil_resistance: Real = physical::coil_resistance(VR, OF);
        DAMPING damping: Real = physical::damping(VR, OF);
        SPRING_STIFFNESS spring_stiffness: Real = physical::spring_stiffness(VR, OF);
        SPRING_REST_POSITION spring_rest_position: Real = physical::spring_rest_position(VR, OF);
        COIL_A coil_a: Real = physical::coil_a(VR, OF);
        COIL_B coil_b: Real = physical::coil_b(VR, OF);
        DELTA_STIFFNESS delta_stiffness: Real = Variable::parameter(VR, "delta_stiffness", 0.0, "N/m", "True minus nominal spring stiffness (the model uncertainty)");
        DELTA_DAMPING delta_damping: Real = Variable::parameter(VR, "delta_damping", 0.0, "kg/s", "True minus nominal damping");
        X_START x_start: Real = Variable::parameter(VR, "x_start", START.x, "m", "Position at start and after every cycle reset (0.01 mm)");
        V_START v_start: Real = Variable::parameter(VR, "v_start", START.v, "m/s", "Velocity at start and after every cycle reset (0.1 mm/s)");
        MAX_SUBSTEP max_substep: Real = Variable::parameter(
            VR,
            "max_substep",
            DEFAULT_MAX_SUBSTEP,
            "s",
            "With integrator = 2 (fixed-step RK4): the largest substep; each communication step is split into equal \
             substeps no longer than this",
        )
        .with_min(1e-12);
    }
    others {
        I_START = Variable::calculated_parameter(
            VR,
            "i_start",
            "A",
            "Current at start and after every reset: balances the true spring force at x_start",
        )
        .initially_depends_on(I_START_INITIAL);
        U = Variable::input(VR, "u", 0.0, "V", "Coil voltage; extrapolated over a step with its input derivatives");
        CYCLE = Variable::input_integer(VR, "cycle", 0, CYCLE_DESCRIPTION);
        X = Variable::output(VR, "x", "m", "Armature position x_a (a continuous state in Model Exchange)")
            .depends_on(&[vr::X])
            .initially_depends_on(&[vr::X_START]);
        V = Variable::output(VR, "v", "m/s", "Armature velocity dx_a/dt (a continuous state in Model Exchange)")
            .depends_on(&[vr::V])
            .initially_depends_on(&[vr::V_START]);
        ACC = Variable::output(VR, "acc", "m/s2", "Armature acceleration of the true plant")
            .depends_on(STATES)
            .initially_depends_on(ACC_INITIAL);
        I = Variable::output(VR, "i", "A", "Coil current (a continuous state in Model Exchange)")
            .depends_on(&[vr::I])
            .initially_depends_on(I_START_INITIAL);
        MAGNETIC_FORCE = Variable::output(VR, "magnetic_force", "N", "Electromagnetic force a i^2/(2(b+x)^2)")
            .depends_on(&[vr::X, vr::I])
            .initially_depends_on(I_START_INITIAL);
        RESETS = Variable::output_integer(VR, "resets", "Number of cycle resets applied since initialization")
            .initially_depends_on(&[]);
        // Last, so that the value references above stay as they were.
        MAX_SUBSTEPS = Variable::parameter_integer(
            VR,
            "max_substeps",
            DEFAULT_MAX_SUBSTEPS,
            "Most internal substeps one doStep may take: a communication step that needs more (h / max_substep) is \
             refused with fmi2Error; at most 1e6, so that no parameter makes one call run for more than about a second",
        )
        .with_min(1.0)
        .with_max(MAX_SUBSTEPS_LIMIT as f64);
        INTEGRATOR = Variable::parameter_integer(
            VR,
            "integrator",
            1,
            "1: error-controlled Dormand-Prince 8(5) at relative tolerance rtol, substeps of at most 0.5 ms (default); \
             2: classical RK4 on equal substeps of at most max_substep",
        )
        .with_min(1.0)
        .with_max(2.0);
        RTOL = Variable::parameter(
            VR,
            "rtol",
            adaptive::DEFAULT_RTOL,
            "1",
            "With integrator = 1: relative tolerance per substep (absolute: rtol times 0.1 mm, 1 mm/s, 1 A); the default \
             keeps one communication step within 1e-9 relative of the exact solution",
        )
        .with_min(adaptive::MIN_RTOL)
        .with_max(1e-3);
        // The state derivatives of Model Exchange (eq. nonlin_model in state form), last so
        // that the value references above stay as they were. In Co-Simulation they are the
        // derivatives at the communication point, with the voltage as last set.
        DER_X = Variable::local(VR, "der(x)", "m/s", "Time derivative of x (= v)")
            .derivative_of(vr::X)
            .depends_on(&[vr::V])
            .initially_depends_on(&[vr::V_START]);
        DER_V = Variable::local(VR, "der(v)", "m/s2", "Time derivative of v (= acc)")
            .derivative_of(vr::V)
            .depends_on(STATES)
            .initially_depends_on(ACC_INITIAL);
        DER_I = Variable::local(
            VR,
            "der(i)",
            "A/s",
            "Time derivative of the coil current, (b+x)/a (u - R i) + i v/(b+x)",
        )
        .derivative_of(vr::I)
        .depends_on(&[vr::U, vr::X, vr::V, vr::I])
        .initially_depends_on(DER_I_INITIAL);
    }
}

/// The value reference of the input clock `cycle_reset` (FMI 3.0 only): after the variables.
pub const CYCLE_RESET: Vr = VARIABLES.len() as Vr;

/// The plant's clocks (FMI 3.0 only; FMI 2.0 has the Int32 input `cycle` alone).
const CLOCKS: &[Clock] = &[Clock::input_triggered(
    CYCLE_RESET,
    "cycle_reset",
    "FMI 3.0: activated by the importer in Event Mode at a cycle boundary, it resets the state to \
     (x_start, v_start, i_start) at that event and counts one reset (the clock path of the cycle reset; the \
     Int32 input 'cycle' is the other, for importers without clocks: use one of the two)",
)];

/// The continuous states (x, v, i): what acc and der(v) depend on.
const STATES: &[Vr] = &[vr::X, vr::V, vr::I];

/// What the start current depends on at initialization: the holding current
/// (b + x_start)·sqrt(2 k_true (x0 − x_start)/a).
const I_START_INITIAL: &[Vr] = &[
    vr::SPRING_STIFFNESS,
    vr::SPRING_REST_POSITION,
    vr::COIL_A,
    vr::COIL_B,
    vr::DELTA_STIFFNESS,
    vr::X_START,
];

/// The start acceleration: the spring, the damping and the magnetic force at the start state
/// (spring and force cancel analytically, not in floating point).
const ACC_INITIAL: &[Vr] = &[
    vr::MASS,
    vr::DAMPING,
    vr::SPRING_STIFFNESS,
    vr::SPRING_REST_POSITION,
    vr::COIL_A,
    vr::COIL_B,
    vr::DELTA_STIFFNESS,
    vr::DELTA_DAMPING,
    vr::X_START,
    vr::V_START,
];

/// The start current's rate: the voltage, the resistance and the start state.
const DER_I_INITIAL: &[Vr] = &[
    vr::COIL_RESISTANCE,
    vr::SPRING_STIFFNESS,
    vr::SPRING_REST_POSITION,
    vr::COIL_A,
    vr::COIL_B,
    vr::DELTA_STIFFNESS,
    vr::X_START,
    vr::V_START,
    vr::U,
];

/// The event indicator's scale [m]: z = (b + x)/GAP_NOMINAL, of order one near the magnet.
pub const GAP_NOMINAL: f64 = 1e-4;

/// The nominal values of the continuous states (x, v, i): the absolute scales of the adaptive
/// integrator (0.1 mm, 1 mm/s, 1 A).
pub const STATE_NOMINALS: [f64; 3] = [1e-4, 1e-3, 1.0];

/// The plant's physical parameters in its table.
pub const PHYSICAL: physical::Vrs = [
    vr::MASS,
    vr::COIL_RESISTANCE,
    vr::DAMPING,
    vr::SPRING_STIFFNESS,
    vr::SPRING_REST_POSITION,
    vr::COIL_A,
    vr::COIL_B,
];

/// The cycle-reset rule, said once for both FMUs' `cycle` inputs and documentation.
#[macro_export]
macro_rules! cycle_reset_rule {
    () => {
        "Cycle counter, the same on both FMUs: a doStep that sees a new value ends the cycle; the plant \
         integrates that step and resets its state to (x_start, v_start, i_start) at the END of the step, \
         so raise it for the step that ends at the cycle boundary"
    };
}

const CYCLE_DESCRIPTION: &str = cycle_reset_rule!();

const DOCUMENTATION: &str = concat!(
    r#"
<h2>Model</h2>
<p>The electromagnetic actuator of M. Benosman, "Multi-Parametric Extremum Seeking-based
Auto-Tuning for Robust Input-Output Linearization Control", IEEE CDC 2015, eq. (nonlin_model),
in SI units:</p>
<pre>
m x'' = k_true (x0 - x) - eta_true x' - a i^2 / (2 (b + x)^2)
u     = R i + a/(b + x) di/dt - a i/(b + x)^2 x'
k_true = spring_stiffness + delta_stiffness,  eta_true = damping + delta_damping
</pre>
<p>The state (x, x', i) starts at (x_start, v_start, i_start), where i_start is the current
whose magnetic force balances the true spring force at x_start.</p>
<h2>Cycle resets</h2>
<p>"#,
    cycle_reset_rule!(),
    r#". The outputs after that step are the reset state: a controller that sees the same new
value on the same step computes its first voltage of the new cycle from the reset state, with no
step of stale control. Nothing else changes the state; the output <code>resets</code> counts the
resets applied.</p>
<h2>Integration and inputs</h2>
<p>fmi2DoStep integrates exactly to t + h. By default (<code>integrator</code> = 1) with
Dormand and Prince's 8th-order Runge-Kutta method, its error estimated per substep by the
embedded 5th-order solution and kept within <code>rtol</code> (relative; absolute rtol times
0.1 mm, 1 mm/s, 1 A), on substeps of at most 0.5 ms: at the default rtol = 1e-8 one
communication step is within 1e-9 relative of the exact solution at every step from 10 us to
1 ms. <code>integrator</code> = 2 is the classical Runge-Kutta method on equal substeps no
longer than <code>max_substep</code>. A step that needs more than <code>max_substeps</code>
substeps is refused with fmi2Error. The voltage is extrapolated over the step
from the derivatives given by fmi2SetRealInputDerivatives (orders 1 and 2):
u(t) = u + u' (t - t_set) + u'' (t - t_set)^2 / 2. Setting u again without derivatives
makes them zero (a held voltage). The plant is open-loop unstable near the magnet: a controller
must either give the derivatives of its voltage or choose its held voltage for the step it
is held over.</p>
<h2>Model Exchange</h2>
<p>Instantiated as fmi2ModelExchange the plant gives its equations to the importer's
integrator: the continuous states are (x, v, i), their derivatives der(x) = v, der(v) = acc and
der(i) from the same equations as above with the voltage u as set (no extrapolation: the
importer sets u whenever it changes). One event indicator, z = (b + x) / 0.1 mm, crosses zero
when the air gap closes: the event that follows returns terminateSimulation = true with the
reason logged (logStatusWarning), and fmi2GetDerivatives returns fmi2Discard (never a NaN) for a
state with the gap closed. The input <code>cycle</code> is discrete: a new value set in Event
Mode resets the state to (x_start, v_start, i_start) at that event (fmi2NewDiscreteStates returns
valuesOfContinuousStatesChanged = true) and counts one reset. The nominal values of the states
are 0.1 mm, 1 mm/s and 1 A. <code>integrator</code>, <code>rtol</code>, <code>max_substep</code>
and <code>max_substeps</code> are the Co-Simulation integrator's and do nothing in Model
Exchange.</p>
<h2>Errors</h2>
<p>A non-finite input is refused with fmi2Error. If the air gap b + x closes or a state stops
being finite during a step, fmi2DoStep returns fmi2Discard, keeps the state of the step start,
and reports fmi2Terminated = true. Every refusal is logged with its reason.</p>
"#
);

/// The plant as the FMI layer sees it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Plant {
    params: Params,
    start: State,
    state: State,
    max_substep: f64,
    last_cycle: i32,
    resets: i32,
}

impl Plant {
    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn state(&self) -> &State {
        &self.state
    }

    /// The outputs and the state derivatives (with the voltage as set) of the state; `Err` if
    /// one is not finite (nothing that is not finite is passed on).
    fn write_outputs(&self, values: &mut Values) -> Result<(), String> {
        let s = &self.state;
        let d = self.params.derivatives(s, values.r(vr::U));
        if !(d.v.is_finite() && d.i.is_finite()) {
            return Err(format!(
                "at x = {} m, v = {} m/s, i = {} A, u = {} V the acceleration {} m/s2 or the current rate {} A/s is not \
                 finite",
                Num(s.x),
                Num(s.v),
                Num(s.i),
                Num(values.r(vr::U)),
                Num(d.v),
                Num(d.i)
            ));
        }
        values.set_r(vr::X, s.x);
        values.set_r(vr::V, s.v);
        values.set_r(vr::ACC, d.v);
        values.set_r(vr::I, s.i);
        values.set_r(vr::MAGNETIC_FORCE, self.params.magnetic_force(s.x, s.i));
        values.set_i(vr::RESETS, self.resets);
        values.set_r(vr::DER_X, d.x);
        values.set_r(vr::DER_V, d.v);
        values.set_r(vr::DER_I, d.i);
        Ok(())
    }

    /// The air gap b + x is open (Model Exchange: the domain of the equations).
    fn gap_check(&self) -> Result<(), String> {
        let g = self.params.coil_b + self.state.x;
        if g > 0.0 {
            Ok(())
        } else {
            Err(format!(
                "the air gap b + x = {} m is closed (x = {} m): the armature reached the magnet",
                Num(g),
                Num(self.state.x)
            ))
        }
    }
}

/// The true plant parameters from the values of the parameters: the physical ones with the
/// uncertainty added.
pub fn params_from(values: &Values) -> Params {
    let nominal = physical::params(values, &PHYSICAL);
    Params {
        damping: nominal.damping + values.r(vr::DELTA_DAMPING),
        spring_stiffness: nominal.spring_stiffness + values.r(vr::DELTA_STIFFNESS),
        ..nominal
    }
}

impl Model for Plant {
    const INFO: ModelInfo = ModelInfo {
        model_identifier: "em_actuator",
        model_name: "em_actuator",
        description: "Electromagnetic actuator (armature, spring, coil) of Benosman, CDC 2015, eq. nonlin_model, \
                      with its state reset at every cycle through the discrete input 'cycle'",
        author: "MES auto-tuning project",
        version: env!("CARGO_PKG_VERSION"),
        variables: VARIABLES,
        capabilities: Capabilities { can_interpolate_inputs: true, max_output_derivative_order: 0 },
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, tolerance: adaptive::DEFAULT_RTOL, step_size: 1e-5 },
        extra_log_categories: &[],
        documentation_html: DOCUMENTATION,
    };

    /// One event indicator: the air gap (b + x) / [`GAP_NOMINAL`].
    const MODEL_EXCHANGE: Option<ModelExchange> = Some(ModelExchange {
        event_indicators: 1,
    });

    fn me_states(&self, x: &mut [f64]) {
        x.copy_from_slice(&[self.state.x, self.state.v, self.state.i]);
    }

    fn me_set_states(&mut self, x: &[f64]) {
        self.state = State {
            x: x[0],
            v: x[1],
            i: x[2],
        };
    }

    fn me_nominals(&self, nominal: &mut [f64]) {
        nominal.copy_from_slice(&STATE_NOMINALS);
    }

    fn me_derivatives(&self, values: &Values, _t: f64, dx: &mut [f64]) -> Result<(), String> {
        self.gap_check()?;
        let d = self.params.derivatives(&self.state, values.r(vr::U));
        dx.copy_from_slice(&[d.x, d.v, d.i]);
        Ok(())
    }

    fn me_event_indicators(&self, _values: &Values, _t: f64, z: &mut [f64]) -> Result<(), String> {
        z[0] = (self.params.coil_b + self.state.x) / GAP_NOMINAL;
        Ok(())
    }

    fn me_values(&self, values: &mut Values, _t: f64) -> Result<(), String> {
        self.gap_check()?;
        self.write_outputs(values)
    }

    /// The gap closed: terminate with the reason; a new `cycle`: the reset of the state.
    fn me_event(
        &mut self,
        values: &mut Values,
        t: f64,
        log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        let mut info = EventInfo::default();
        if let Err(why) = self.gap_check() {
            log.warning(&format!(
                "at t = {} s {why}; the simulation stops (terminateSimulation = fmi2True)",
                Num(t)
            ));
            info.terminate_simulation = true;
            return Ok(info);
        }
        let cycle = values.i(vr::CYCLE);
        if cycle != self.last_cycle {
            self.state = self.start;
            self.resets += 1;
            if log.events_enabled() {
                log.event(&format!(
                    "cycle {} -> {cycle}: state reset to (x, v, i) = ({}, {}, {}) at the event t = {}",
                    self.last_cycle, self.start.x, self.start.v, self.start.i, t
                ));
            }
            self.last_cycle = cycle;
            info.values_of_continuous_states_changed = true;
        }
        self.write_outputs(values).map_err(StepError::Error)?;
        Ok(info)
    }

    const CLOCKS: &'static [Clock] = CLOCKS;

    /// FMI 3.0 Event Mode: `cycle_reset` active resets the state, as a new `cycle` does at the
    /// end of a step (the same state and outputs: the reset is applied at the boundary time in
    /// both paths, docs/design.md); the outputs follow the inputs as set.
    fn clock_event(
        &mut self,
        values: &mut Values,
        active: &[Vr],
        t: f64,
        log: &dyn EventLog,
    ) -> Result<EventInfo, StepError> {
        let mut info = EventInfo::default();
        if let Some(&other) = active.iter().find(|&&c| c != CYCLE_RESET) {
            return Err(StepError::Error(format!(
                "value reference {other} is not a clock of this model"
            )));
        }
        let reset = !active.is_empty();
        let before = (self.state, self.resets);
        if reset {
            self.state = self.start;
            self.resets += 1;
        }
        // write_outputs changes nothing in `values` when it fails.
        if let Err(e) = self.write_outputs(values) {
            (self.state, self.resets) = before;
            return Err(StepError::Discard(e));
        }
        if reset {
            info.values_of_continuous_states_changed = true;
            if log.events_enabled() {
                log.event(&format!(
                    "clock cycle_reset: state reset to (x, v, i) = ({}, {}, {}) at the event t = {}",
                    self.start.x, self.start.v, self.start.i, t
                ));
            }
        }
        Ok(info)
    }

    fn new(values: &Values) -> Self {
        let params = params_from(values);
        let start = State {
            x: values.r(vr::X_START),
            v: values.r(vr::V_START),
            i: 0.0,
        };
        Plant {
            params,
            start,
            state: start,
            max_substep: values.r(vr::MAX_SUBSTEP),
            last_cycle: values.i(vr::CYCLE),
            resets: 0,
        }
    }

    fn initialize(&mut self, values: &mut Values, _start_time: f64) -> Result<(), String> {
        let params = params_from(values);
        params.validate()?;
        let x = values.r(vr::X_START);
        if params.coil_b + x <= 0.0 {
            return Err(format!(
                "x_start = {x} m closes the gap (coil_b + x_start must be positive)"
            ));
        }
        let i = params.holding_current(x).ok_or_else(|| {
            format!(
                "i_start: no current balances the spring at x_start = {x} m: the true spring force k_true (x0 - x_start) = {} N is negative",
                params.spring_stiffness * (params.spring_rest_position - x)
            )
        })?;
        let start = State {
            x,
            v: values.r(vr::V_START),
            i,
        };
        let acc = params.acceleration(&start);
        if !(i.is_finite() && acc.is_finite() && params.magnetic_force(x, i).is_finite()) {
            return Err(format!(
                "i_start = {} A, acceleration {} m/s2 at x_start = {} m: the parameters give no finite start state",
                Num(i),
                Num(acc),
                Num(x)
            ));
        }
        let max_substep = values.r(vr::MAX_SUBSTEP);
        if !(max_substep > 0.0) {
            return Err(format!("max_substep = {max_substep} s must be positive"));
        }
        values.set_r(vr::I_START, i);
        self.params = params;
        self.start = State {
            x,
            v: values.r(vr::V_START),
            i,
        };
        self.state = self.start;
        self.max_substep = max_substep;
        self.last_cycle = values.i(vr::CYCLE);
        self.resets = 0;
        self.write_outputs(values)
    }

    /// A restored state: after initialization its parameters, reset state and substep must be
    /// those its values give (one source of truth: the values; the model's copies must agree),
    /// its physics valid as initialization requires, its state finite with the gap open.
    fn check_restored(&self, values: &Values, initialized: bool) -> Result<Values, String> {
        let mut derived = values.clone();
        if !initialized {
            return Ok(derived);
        }
        let params = params_from(values);
        params.validate()?;
        let p = &self.params;
        for (name, ours, theirs) in [
            ("mass", p.mass, params.mass),
            ("coil_resistance", p.coil_resistance, params.coil_resistance),
            ("damping (with delta_damping)", p.damping, params.damping),
            (
                "spring_stiffness (with delta_stiffness)",
                p.spring_stiffness,
                params.spring_stiffness,
            ),
            (
                "spring_rest_position",
                p.spring_rest_position,
                params.spring_rest_position,
            ),
            ("coil_a", p.coil_a, params.coil_a),
            ("coil_b", p.coil_b, params.coil_b),
        ] {
            if ours.to_bits() != theirs.to_bits() {
                return Err(format!(
                    "the model's {name} = {} is not its parameter value {}",
                    Num(ours),
                    Num(theirs)
                ));
            }
        }
        let x = values.r(vr::X_START);
        if params.coil_b + x <= 0.0 {
            return Err(format!("x_start = {} m closes the gap", Num(x)));
        }
        let i = params
            .holding_current(x)
            .ok_or_else(|| format!("no current balances the spring at x_start = {} m", Num(x)))?;
        let start = State {
            x,
            v: values.r(vr::V_START),
            i,
        };
        if self.start != start {
            return Err(format!(
                "the model's reset state {:?} is not (x_start, v_start, i_start) = {start:?}",
                self.start
            ));
        }
        if self.max_substep.to_bits() != values.r(vr::MAX_SUBSTEP).to_bits() {
            return Err(format!(
                "the model's max_substep = {} s is not its parameter value {} s",
                Num(self.max_substep),
                Num(values.r(vr::MAX_SUBSTEP))
            ));
        }
        let s = &self.state;
        if !(s.is_finite() && params.coil_b + s.x > 0.0) {
            return Err(format!(
                "the plant state {s:?} is not finite or has the gap closed"
            ));
        }
        if self.resets < 0 {
            return Err(format!("resets = {}", self.resets));
        }
        derived.set_r(vr::I_START, i);
        self.write_outputs(&mut derived)?;
        Ok(derived)
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let bound = values.i(vr::MAX_SUBSTEPS);
        let u = inputs[vr::U as usize];
        // Time of the step start on the input polynomial's clock (0 when u was set now).
        let offset = t - u.t0;
        let u_of = |tau: f64| u.at_offset(offset + tau);
        let fixed = values.i(vr::INTEGRATOR) == 2;
        let substep = if fixed {
            self.max_substep
        } else {
            adaptive::MAX_SUBSTEP
        };
        let least = (h / substep).ceil();
        if least > bound as f64 {
            return Err(StepError::Error(format!(
                "communicationStepSize {} s needs at least {} substeps of at most {} s, more than max_substeps = {bound}",
                Num(h),
                Num(least),
                Num(substep)
            )));
        }
        let next = if fixed {
            physics::integrate(&self.params, &self.state, &u_of, t, h, self.max_substep)
                .map_err(|f| StepError::Discard(f.to_string()))?
        } else {
            let rtol = values.r(vr::RTOL);
            match adaptive::integrate(&self.params, &self.state, &u_of, t, h, rtol, bound as u32) {
                Ok((next, _)) => next,
                Err(adaptive::StepFailure::Physics(f)) => {
                    return Err(StepError::Discard(f.to_string()))
                }
                Err(e) => return Err(StepError::Error(e.to_string())),
            }
        };
        // The state may be finite while the force is not: the gap all but closed.
        let acc = self.params.acceleration(&next);
        if !(acc.is_finite() && self.params.magnetic_force(next.x, next.i).is_finite()) {
            return Err(StepError::Discard(format!(
                "at t = {} s the magnetic force is not finite (x = {} m, i = {} A): the armature reached the magnet",
                Num(t + h),
                Num(next.x),
                Num(next.i)
            )));
        }
        let cycle = values.i(vr::CYCLE);
        // The outputs of the step's end must be finite before anything changes.
        let end = if cycle != self.last_cycle {
            self.start
        } else {
            next
        };
        let d = self.params.derivatives(&end, values.r(vr::U));
        if !(d.v.is_finite() && d.i.is_finite()) {
            return Err(StepError::Discard(format!(
                "at t = {} s the current rate {} A/s is not finite (x = {} m, i = {} A, u = {} V)",
                Num(t + h),
                Num(d.i),
                Num(end.x),
                Num(end.i),
                Num(values.r(vr::U))
            )));
        }
        if cycle != self.last_cycle {
            // The reset takes effect at the end of the step in which the new cycle is seen.
            self.state = self.start;
            self.resets += 1;
            if log.events_enabled() {
                log.event(&format!(
                    "cycle {} -> {cycle}: state reset to (x, v, i) = ({}, {}, {}) at t = {}",
                    self.last_cycle,
                    self.start.x,
                    self.start.v,
                    self.start.i,
                    t + h
                ));
            }
            self.last_cycle = cycle;
        } else {
            self.state = next;
        }
        self.write_outputs(values).map_err(StepError::Discard)
    }
}
