//! Benchmark phases: the same scenario stepped by
//!
//! - `model`: the monolithic floor. The plant's and the controller's model structs
//!   (`fmu_plant::Plant`, `fmu_controller::Controller`) called through `fmi2_slave::Model`
//!   directly in one Rust loop: the same RK4 and the same control/learning code as the FMUs, the
//!   same sequence of `do_step` calls and the same input polynomials, but no FMI at all (no
//!   state machine, no value-reference checks, no C ABI). What is left is the models' work.
//! - `instance`: the same through `fmi2_slave::Instance` (the FMUs' safe-Rust FMI layer, as in
//!   fmu-controller/tests/common/mod.rs): adds the layer's bookkeeping but no C ABI, no
//!   dynamic loading.
//! - `native`: the native master through the FMUs' C ABI (`native::run_loaded`).
//! - `reference`: the adaptive continuous-time reference `monolithic::run` (Dop853, rtol 1e-11),
//!   for information: it does not sample at h.
//!
//! Each phase reports the wall time of its loop only (setup excluded), the cost Q per cycle
//! (so the phases can be checked to compute the same thing) and the peak resident memory of
//! its process (VmHWM). The `bench` command runs every phase in a child process of its own, so
//! each VmHWM belongs to one phase.

use std::time::Instant;

use fmi2_slave::{EventLog, InputPolynomial, Instance, LogSink, Model, Status, Values};
use fmu_controller::{monolithic, settings_from, vr as cvr, Controller};
use fmu_plant::{params_from, physics::State, vr as pvr, Plant};
use serde::{Deserialize, Serialize};

use crate::native::{self, steps_per_cycle, vm_hwm_kib, FmuLib, Options};
use crate::scenario::{apply, Scenario};

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PhaseResult {
    pub phase: String,
    pub cycles: usize,
    pub step_size: f64,
    pub macro_steps: u64,
    pub loop_seconds: f64,
    pub seconds_per_cycle: f64,
    pub us_per_macro_step: f64,
    pub q: Vec<f64>,
    pub peak_rss_kib: Option<u64>,
}

fn result(phase: &str, sc: &Scenario, steps: u64, loop_s: f64, q: Vec<f64>) -> PhaseResult {
    PhaseResult {
        phase: phase.into(),
        cycles: sc.cycles,
        step_size: sc.step_size,
        macro_steps: steps,
        loop_seconds: loop_s,
        seconds_per_cycle: loop_s / sc.cycles.max(1) as f64,
        us_per_macro_step: 1e6 * loop_s / steps.max(1) as f64,
        q,
        peak_rss_kib: vm_hwm_kib(),
    }
}

struct NoEvents;

impl EventLog for NoEvents {
    fn events_enabled(&self) -> bool {
        false
    }
    fn event(&self, _: &str) {}
}

fn inputs_of(values: &Values) -> Vec<InputPolynomial> {
    values
        .real
        .iter()
        .map(|&value| InputPolynomial {
            value,
            ..Default::default()
        })
        .collect()
}

const Y_PLANT: [u32; 4] = [pvr::X, pvr::V, pvr::ACC, pvr::I];
const Y_CONTROLLER: [u32; 4] = [cvr::X, cvr::V, cvr::ACC, cvr::I];

/// The monolithic floor: the model structs in one loop, no FMI. Mirrors what the FMI layer
/// does with the values and input polynomials, so Q is bit-identical to the FMUs'.
pub fn model(sc: &Scenario) -> Result<PhaseResult, String> {
    let mut pv = apply(&Plant::INFO, &sc.plant)?;
    let mut cv = apply(&Controller::INFO, &sc.controller)?;
    let h = sc.step_size;
    let steps = steps_per_cycle(cv.r(cvr::CYCLE_TIME), h).map_err(|e| e.to_string())?;
    // The layer creates the models from the start values and initializes them from the set
    // parameters; in Initialization Mode at the first get (plant, then controller after its
    // inputs are set) and again at fmi2ExitInitializationMode.
    let mut plant = Plant::new(&Values::from_start(Plant::INFO.variables));
    let mut controller = Controller::new(&Values::from_start(Controller::INFO.variables));
    let mut pin = inputs_of(&pv);
    let cin = inputs_of(&cv);
    plant.initialize(&mut pv, 0.0)?;
    for (p, c) in Y_PLANT.iter().zip(Y_CONTROLLER) {
        cv.set_r(c, pv.r(*p));
    }
    controller.initialize(&mut cv, 0.0)?;
    let u = cv.r(cvr::U);
    pv.set_r(pvr::U, u);
    let set_u = |pin: &mut [InputPolynomial], u: f64, t0: f64, d1: f64, d2: f64| {
        pin[pvr::U as usize] = InputPolynomial {
            value: u,
            t0,
            d1,
            d2,
        };
    };
    plant.initialize(&mut pv, 0.0)?;
    controller.initialize(&mut cv, 0.0)?;
    let d1 = controller.output_derivative(&cv, cvr::U, 1)?;
    let d2 = controller.output_derivative(&cv, cvr::U, 2)?;
    set_u(&mut pin, u, 0.0, d1, d2);
    let log = NoEvents;
    let step_err = |e: fmi2_slave::StepError| format!("{e:?}");
    let mut q = Vec::with_capacity(sc.cycles);
    let t_loop = Instant::now();
    let mut k_total: u64 = 0;
    // The FMI layer steps its model on the FMU's own clock (the sum of the steps, which the
    // master's t = k*h matches to rounding); both FMUs' clocks are the same sum.
    let mut t: f64 = 0.0;
    for cycle in 1..=sc.cycles {
        for k in 0..steps {
            if k == steps - 1 {
                pv.set_i(pvr::CYCLE, cycle as i32);
                cv.set_i(cvr::CYCLE, cycle as i32);
            }
            plant.do_step(&mut pv, &pin, t, h, &log).map_err(step_err)?;
            for (p, c) in Y_PLANT.iter().zip(Y_CONTROLLER) {
                cv.set_r(c, pv.r(*p));
            }
            controller
                .do_step(&mut cv, &cin, t, h, &log)
                .map_err(step_err)?;
            t += h;
            let u = cv.r(cvr::U);
            pv.set_r(pvr::U, u);
            let d1 = controller.output_derivative(&cv, cvr::U, 1)?;
            let d2 = controller.output_derivative(&cv, cvr::U, 2)?;
            set_u(&mut pin, u, t, d1, d2);
            k_total += 1;
        }
        q.push(cv.r(cvr::Q));
    }
    let loop_s = t_loop.elapsed().as_secs_f64();
    Ok(result("model", sc, k_total, loop_s, q))
}

struct NoSink;

impl LogSink for NoSink {
    fn log(&self, _: Status, _: &str, _: &str) {}
}

/// The same through `fmi2_slave::Instance` (the safe-Rust FMI layer, no C ABI).
pub fn instance(sc: &Scenario) -> Result<PhaseResult, String> {
    let st = |what: &'static str| move |s: Status| format!("{what}: {s:?}");
    let mut plant = Instance::<Plant, NoSink>::new(
        "plant",
        &fmi2_slave::xml::guid(&Plant::INFO),
        NoSink,
        false,
    )
    .map_err(|e| e.1)?;
    let mut controller = Instance::<Controller, NoSink>::new(
        "controller",
        &fmi2_slave::xml::guid(&Controller::INFO),
        NoSink,
        false,
    )
    .map_err(|e| e.1)?;
    let pv = apply(&Plant::INFO, &sc.plant)?;
    let cv = apply(&Controller::INFO, &sc.controller)?;
    let h = sc.step_size;
    let steps = steps_per_cycle(cv.r(cvr::CYCLE_TIME), h).map_err(|e| e.to_string())?;
    plant
        .setup_experiment(None, 0.0, None)
        .map_err(st("setup"))?;
    controller
        .setup_experiment(None, 0.0, None)
        .map_err(st("setup"))?;
    // The scenario's parameters (only those it names, as the masters do).
    for (name, _) in &sc.plant {
        let v = Plant::INFO
            .by_name(name)
            .ok_or(format!("plant: no {name}"))?;
        plant
            .set_real(&[v.vr], &[pv.r(v.vr)])
            .map_err(st("plant parameter"))?;
    }
    for (name, _) in &sc.controller {
        let v = Controller::INFO
            .by_name(name)
            .ok_or(format!("controller: no {name}"))?;
        let r = match v.ty {
            fmi2_slave::VarType::Real => controller.set_real(&[v.vr], &[cv.r(v.vr)]),
            fmi2_slave::VarType::Integer => controller.set_integer(&[v.vr], &[cv.i(v.vr)]),
            fmi2_slave::VarType::Boolean => controller.set_boolean(&[v.vr], &[cv.b(v.vr)]),
            fmi2_slave::VarType::String => Err(Status::Error),
        };
        r.map_err(st("controller parameter"))?;
    }
    plant.enter_initialization_mode().map_err(st("init"))?;
    controller.enter_initialization_mode().map_err(st("init"))?;
    let mut y = [0.0; 4];
    plant.get_real(&Y_PLANT, &mut y).map_err(st("get y"))?;
    controller
        .set_real(&Y_CONTROLLER, &y)
        .map_err(st("set y"))?;
    let mut u = [0.0];
    controller
        .get_real(&[cvr::U], &mut u)
        .map_err(st("get u"))?;
    plant.set_real(&[pvr::U], &u).map_err(st("set u"))?;
    plant.exit_initialization_mode().map_err(st("exit"))?;
    controller.exit_initialization_mode().map_err(st("exit"))?;
    let mut du = [0.0; 2];
    controller
        .get_real_output_derivatives(&[cvr::U, cvr::U], &[1, 2], &mut du)
        .map_err(st("get du"))?;
    plant
        .set_real_input_derivatives(&[pvr::U, pvr::U], &[1, 2], &du)
        .map_err(st("set du"))?;
    let mut q = Vec::with_capacity(sc.cycles);
    let t_loop = Instant::now();
    let mut k_total: u64 = 0;
    for cycle in 1..=sc.cycles {
        for k in 0..steps {
            let t = k_total as f64 * h;
            if k == steps - 1 {
                plant
                    .set_integer(&[pvr::CYCLE], &[cycle as i32])
                    .map_err(st("cycle"))?;
                controller
                    .set_integer(&[cvr::CYCLE], &[cycle as i32])
                    .map_err(st("cycle"))?;
            }
            plant.do_step(t, h).map_err(st("plant doStep"))?;
            plant.get_real(&Y_PLANT, &mut y).map_err(st("get y"))?;
            controller
                .set_real(&Y_CONTROLLER, &y)
                .map_err(st("set y"))?;
            controller.do_step(t, h).map_err(st("controller doStep"))?;
            controller
                .get_real(&[cvr::U], &mut u)
                .map_err(st("get u"))?;
            plant.set_real(&[pvr::U], &u).map_err(st("set u"))?;
            controller
                .get_real_output_derivatives(&[cvr::U, cvr::U], &[1, 2], &mut du)
                .map_err(st("get du"))?;
            plant
                .set_real_input_derivatives(&[pvr::U, pvr::U], &[1, 2], &du)
                .map_err(st("set du"))?;
            k_total += 1;
        }
        q.push(controller.values().r(cvr::Q));
    }
    let loop_s = t_loop.elapsed().as_secs_f64();
    Ok(result("instance", sc, k_total, loop_s, q))
}

/// The native master through the FMUs (loop time as the master reports it).
pub fn native(
    sc: &Scenario,
    plant_fmu: &std::path::Path,
    controller_fmu: &std::path::Path,
) -> Result<PhaseResult, String> {
    let plant = FmuLib::load(plant_fmu).map_err(|e| e.to_string())?;
    let controller = FmuLib::load(controller_fmu).map_err(|e| e.to_string())?;
    let opts = Options {
        progress: false,
        ..Options::default()
    };
    let out = native::run_loaded(&plant, &controller, sc, &opts).map_err(|e| e.to_string())?;
    let mut r = result(
        "native",
        sc,
        out.timing.macro_steps,
        out.timing.loop_seconds,
        out.q(),
    );
    r.peak_rss_kib = vm_hwm_kib();
    Ok(r)
}

/// The adaptive continuous-time reference (no sampling at h).
pub fn reference(sc: &Scenario) -> Result<PhaseResult, String> {
    let pv = apply(&Plant::INFO, &sc.plant)?;
    let cv = apply(&Controller::INFO, &sc.controller)?;
    let params = params_from(&pv);
    let x0 = pv.r(pvr::X_START);
    let start = State {
        x: x0,
        v: pv.r(pvr::V_START),
        i: params
            .holding_current(x0)
            .ok_or("no holding current at x_start")?,
    };
    let settings = settings_from(&cv)?;
    let opts = monolithic::Options::default();
    let t = Instant::now();
    let cycles = monolithic::run(&params, &start, &settings, sc.cycles, &opts)?;
    let loop_s = t.elapsed().as_secs_f64();
    let steps = cycles.iter().map(|c| c.steps as u64).sum();
    Ok(result(
        "reference",
        sc,
        steps,
        loop_s,
        cycles.iter().map(|c| c.q).collect(),
    ))
}
