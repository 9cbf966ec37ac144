//! The benchmark's floor: a model's equations driven as a [`Slave`] with none of the FMI
//! layer (no state machine, no value-reference checks, no logging, no C ABI). It keeps only
//! what the layer does to the model's data — the values, the input polynomials, the
//! initialization when Initialization Mode outputs are read and at its exit, and the FMU's own
//! clock — so that the loop computes bit for bit what it computes through the FMUs.

use fmi2_slave::{EventLog, InputPolynomial, Model, StepError, Values, VarType, Vr};

use crate::slave::{Error, Group, Result, Slave};

struct NoEvents;

impl EventLog for NoEvents {
    fn events_enabled(&self) -> bool {
        false
    }
    fn event(&self, _: &str) {}
}

/// A model with its values, and nothing else.
pub struct Bare<M: Model> {
    name: String,
    model: M,
    values: Values,
    inputs: Vec<InputPolynomial>,
    time: f64,
    initializing: bool,
    /// A set since the last initialization (Initialization Mode outputs are recomputed).
    dirty: bool,
}

impl<M: Model> Bare<M> {
    pub fn new(name: &str) -> Bare<M> {
        let values = Values::from_start(M::INFO.variables);
        let inputs = values
            .real
            .iter()
            .map(|&value| InputPolynomial {
                value,
                ..Default::default()
            })
            .collect();
        Bare {
            name: name.to_string(),
            model: M::new(&values),
            values,
            inputs,
            time: 0.0,
            initializing: false,
            dirty: true,
        }
    }

    fn fail(&self, call: &str, message: String) -> Error {
        Error {
            fmu: self.name.clone(),
            call: call.to_string(),
            variables: Vec::new(),
            status: Some(fmi2_slave::Status::Error as u32),
            messages: vec![message],
        }
    }

    fn refresh(&mut self, call: &str) -> Result<()> {
        if self.initializing && self.dirty {
            self.model
                .initialize(&mut self.values, self.time)
                .map_err(|e| self.fail(call, e))?;
            self.dirty = false;
        }
        Ok(())
    }

    fn set(&mut self) {
        self.dirty = true;
    }
}

impl<M: Model> Slave for Bare<M> {
    fn name(&self) -> &str {
        &self.name
    }

    fn variable(&self, name: &str) -> Option<(Vr, VarType)> {
        M::INFO.by_name(name).map(|v| (v.vr, v.ty))
    }

    fn variable_names(&self) -> Vec<&str> {
        M::INFO.variables.iter().map(|v| v.name).collect()
    }

    fn setup_experiment(&mut self, start: f64, _stop: Option<f64>) -> Result<()> {
        self.time = start;
        for p in &mut self.inputs {
            p.t0 = start;
        }
        Ok(())
    }

    fn enter_initialization_mode(&mut self) -> Result<()> {
        self.initializing = true;
        self.dirty = true;
        Ok(())
    }

    fn exit_initialization_mode(&mut self) -> Result<()> {
        self.dirty = true;
        self.refresh("fmi2ExitInitializationMode")?;
        self.initializing = false;
        Ok(())
    }

    fn get_real(&mut self, g: &Group, out: &mut [f64]) -> Result<()> {
        self.refresh("fmi2GetReal")?;
        for (o, &vr) in out.iter_mut().zip(&g.vrs) {
            *o = self.values.r(vr);
        }
        Ok(())
    }

    fn set_real(&mut self, g: &Group, values: &[f64]) -> Result<()> {
        for (&vr, &x) in g.vrs.iter().zip(values) {
            self.values.set_r(vr, x);
            self.inputs[vr as usize] = InputPolynomial {
                value: x,
                t0: self.time,
                d1: 0.0,
                d2: 0.0,
            };
        }
        self.set();
        Ok(())
    }

    fn get_integer(&mut self, g: &Group, out: &mut [i32]) -> Result<()> {
        self.refresh("fmi2GetInteger")?;
        for (o, &vr) in out.iter_mut().zip(&g.vrs) {
            *o = self.values.i(vr);
        }
        Ok(())
    }

    fn set_integer(&mut self, g: &Group, values: &[i32]) -> Result<()> {
        for (&vr, &x) in g.vrs.iter().zip(values) {
            self.values.set_i(vr, x);
        }
        self.set();
        Ok(())
    }

    fn get_boolean(&mut self, g: &Group, out: &mut [bool]) -> Result<()> {
        self.refresh("fmi2GetBoolean")?;
        for (o, &vr) in out.iter_mut().zip(&g.vrs) {
            *o = self.values.b(vr);
        }
        Ok(())
    }

    fn set_boolean(&mut self, g: &Group, values: &[bool]) -> Result<()> {
        for (&vr, &x) in g.vrs.iter().zip(values) {
            self.values.set_b(vr, x);
        }
        self.set();
        Ok(())
    }

    fn get_real_output_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        out: &mut [f64],
    ) -> Result<()> {
        for ((o, &vr), &order) in out.iter_mut().zip(&g.vrs).zip(orders) {
            *o = self
                .model
                .output_derivative(&self.values, vr, order as u32)
                .map_err(|e| self.fail("fmi2GetRealOutputDerivatives", e))?;
        }
        Ok(())
    }

    fn set_real_input_derivatives(
        &mut self,
        g: &Group,
        orders: &[i32],
        values: &[f64],
    ) -> Result<()> {
        let t = self.time;
        for ((&vr, &order), &x) in g.vrs.iter().zip(orders).zip(values) {
            self.inputs[vr as usize].set_derivative(t, order, x);
        }
        Ok(())
    }

    fn do_step(&mut self, _t: f64, h: f64) -> Result<()> {
        // On the FMU's own clock, as the layer steps its model.
        let t = self.time;
        self.model
            .do_step(&mut self.values, &self.inputs, t, h, &NoEvents)
            .map_err(|e| match e {
                StepError::Discard(m) | StepError::Error(m) => self.fail("fmi2DoStep", m),
            })?;
        self.time = t + h;
        Ok(())
    }
}
