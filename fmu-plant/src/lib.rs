//! The electromagnetic actuator FMU (`em_actuator`): the variable table and the equations.
//! The C ABI comes from the shared `fmi2-slave` layer, instantiated in `fmu-plant/cdylib`.

pub mod physics;

use fmi2_slave::{
    Capabilities, DefaultExperiment, EventLog, InputPolynomial, Model, ModelInfo, StepError,
    Values, Variable,
};
use serde::{Deserialize, Serialize};

use physics::{Params, State};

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
    pub const DELTA_STIFFNESS: Vr = 7;
    pub const DELTA_DAMPING: Vr = 8;
    pub const X_START: Vr = 9;
    pub const V_START: Vr = 10;
    pub const MAX_SUBSTEP: Vr = 11;
    pub const I_START: Vr = 12;
    pub const U: Vr = 13;
    pub const CYCLE: Vr = 14;
    pub const X: Vr = 15;
    pub const V: Vr = 16;
    pub const ACC: Vr = 17;
    pub const I: Vr = 18;
    pub const MAGNETIC_FORCE: Vr = 19;
    pub const RESETS: Vr = 20;
}

/// Default bound on the internal RK4 substep [s]: a communication step of 1e-5 s is two
/// substeps. From the default start with a held or ramped voltage that step agrees with a
/// tight reference (Dopri5, rtol 1e-13) to about 1e-13 relative in x and i and 3e-10 in v,
/// and within 1e-9 in every state even with a second input derivative of 2e9 V/s² (test
/// `one_step_matches_tight_reference` in tests/physics.rs).
pub const DEFAULT_MAX_SUBSTEP: f64 = 5e-6;

pub const VARIABLES: &[Variable] = &[
    Variable::parameter(vr::MASS, "mass", 0.27, "kg", "Armature mass m").with_min(0.0),
    Variable::parameter(vr::COIL_RESISTANCE, "coil_resistance", 6.0, "Ohm", "Coil resistance R").with_min(0.0),
    Variable::parameter(vr::DAMPING, "damping", 7.53, "kg/s", "Nominal damping coefficient eta"),
    Variable::parameter(vr::SPRING_STIFFNESS, "spring_stiffness", 1.58e5, "N/m", "Nominal spring stiffness k (158 N/mm)"),
    Variable::parameter(vr::SPRING_REST_POSITION, "spring_rest_position", 8e-3, "m", "Rest position x0 of the spring"),
    Variable::parameter(vr::COIL_A, "coil_a", 14.96e-6, "N.m2/A2", "Coil constant a (inductance L = a/(b+x))").with_min(0.0),
    Variable::parameter(vr::COIL_B, "coil_b", 4e-5, "m", "Coil constant b (magnetic gap offset)").with_min(0.0),
    Variable::parameter(vr::DELTA_STIFFNESS, "delta_stiffness", 0.0, "N/m", "True minus nominal spring stiffness"),
    Variable::parameter(vr::DELTA_DAMPING, "delta_damping", 0.0, "kg/s", "True minus nominal damping"),
    Variable::parameter(vr::X_START, "x_start", 1e-5, "m", "Position at start and after every cycle reset (0.01 mm)"),
    Variable::parameter(vr::V_START, "v_start", 1e-4, "m/s", "Velocity at start and after every cycle reset (0.1 mm/s)"),
    Variable::parameter(
        vr::MAX_SUBSTEP,
        "max_substep",
        DEFAULT_MAX_SUBSTEP,
        "s",
        "Largest internal RK4 substep; each communication step is split into equal substeps no longer than this",
    )
    .with_min(1e-12),
    Variable::calculated_parameter(
        vr::I_START,
        "i_start",
        "A",
        "Current at start and after every reset: balances the true spring force at x_start",
    ),
    Variable::input(vr::U, "u", 0.0, "V", "Coil voltage; extrapolated over a step with its input derivatives"),
    Variable::input_integer(
        vr::CYCLE,
        "cycle",
        0,
        "Cycle counter: a doStep that sees a new value resets the state to (x_start, v_start, i_start) at the END of that step",
    ),
    Variable::output(vr::X, "x", "m", "Armature position x_a"),
    Variable::output(vr::V, "v", "m/s", "Armature velocity dx_a/dt"),
    Variable::output(vr::ACC, "acc", "m/s2", "Armature acceleration of the true plant"),
    Variable::output(vr::I, "i", "A", "Coil current"),
    Variable::output(vr::MAGNETIC_FORCE, "magnetic_force", "N", "Electromagnetic force a i^2/(2(b+x)^2)"),
    Variable::output_integer(vr::RESETS, "resets", "Number of cycle resets applied since initialization"),
];

const DOCUMENTATION: &str = r#"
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
<p>The paper resets the state at every cycle. The Integer input <code>cycle</code> signals a
reset: when an fmi2DoStep begins with a value of <code>cycle</code> different from the one seen
at the previous fmi2DoStep (or at the end of initialization), the plant integrates that step
from its current state as usual and applies the reset <b>at the end of the step</b>, so the
outputs after that step are the reset state. A master that raises <code>cycle</code> for the
step ending at the cycle boundary therefore reads the reset state at the boundary, and the
controller's first sample of the new cycle is computed from it: no step of stale control.
Nothing else changes the state. The output <code>resets</code> counts the resets applied.</p>
<h2>Integration and inputs</h2>
<p>fmi2DoStep integrates exactly to t + h with the classical Runge-Kutta method on equal
substeps no longer than <code>max_substep</code>. The voltage is extrapolated over the step
from the derivatives given by fmi2SetRealInputDerivatives (orders 1 and 2):
u(t) = u + u' (t - t_set) + u'' (t - t_set)^2 / 2. Setting u again without derivatives
makes them zero. With a held voltage this open-loop unstable plant cannot be co-simulated at
practical step sizes; forward the controller's output derivative.</p>
<h2>Errors</h2>
<p>A non-finite input is refused with fmi2Error. If the air gap b + x closes or a state stops
being finite during a step, fmi2DoStep returns fmi2Discard, keeps the state of the step start,
and reports fmi2Terminated = true. Every refusal is logged with its reason.</p>
"#;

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

    fn write_outputs(&self, values: &mut Values) {
        let s = &self.state;
        values.set_r(vr::X, s.x);
        values.set_r(vr::V, s.v);
        values.set_r(vr::ACC, self.params.acceleration(s));
        values.set_r(vr::I, s.i);
        values.set_r(vr::MAGNETIC_FORCE, self.params.magnetic_force(s.x, s.i));
        values.set_i(vr::RESETS, self.resets);
    }
}

/// The true plant parameters from the values of the parameters.
pub fn params_from(values: &Values) -> Params {
    Params {
        mass: values.r(vr::MASS),
        coil_resistance: values.r(vr::COIL_RESISTANCE),
        damping: values.r(vr::DAMPING) + values.r(vr::DELTA_DAMPING),
        spring_stiffness: values.r(vr::SPRING_STIFFNESS) + values.r(vr::DELTA_STIFFNESS),
        spring_rest_position: values.r(vr::SPRING_REST_POSITION),
        coil_a: values.r(vr::COIL_A),
        coil_b: values.r(vr::COIL_B),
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
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, tolerance: 1e-10, step_size: 1e-5 },
        extra_log_categories: &[],
        documentation_html: DOCUMENTATION,
    };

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
        self.write_outputs(values);
        Ok(())
    }

    fn do_step(
        &mut self,
        values: &mut Values,
        inputs: &[InputPolynomial],
        t: f64,
        h: f64,
        log: &dyn EventLog,
    ) -> Result<(), StepError> {
        let u = inputs[vr::U as usize];
        // Time of the step start on the input polynomial's clock (0 when u was set now).
        let offset = t - u.t0;
        let next = physics::integrate(
            &self.params,
            &self.state,
            &|tau| u.at_offset(offset + tau),
            t,
            h,
            self.max_substep,
        )
        .map_err(|f| StepError::Discard(f.to_string()))?;
        let cycle = values.i(vr::CYCLE);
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
        self.write_outputs(values);
        Ok(())
    }
}
