//! A whole run of a scenario through the FMUs' shared libraries, as the fmpy master's `run`:
//! instantiate, initialize, the cycles with the [`Recorder`], the timing. FMI 2.0
//! ([`FmuLib`], Co-Simulation or Model Exchange) or FMI 3.0 Co-Simulation ([`Fmu3Lib`], the held
//! couplings, the plant's boundary through its Int32 `cycle` or its clock `cycle_reset`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use cosim::{Coupling, Loop, MeLoop, MeOptions, MeStats, Recorder, Result, Scenario, Slave};

use super::imported::Imported;
use super::imported3::Imported3;
use super::library::FmuLib;
use super::library3::{fmi_version, Fmu3Lib};
use super::output::FmuInfo;

/// Options of a run that are not in the scenario.
#[derive(Clone, Debug)]
pub struct Options {
    pub progress: bool,
    /// loggingOn at fmi2Instantiate (the FMUs then also log events).
    pub fmu_logging: bool,
    /// The noSetFMUStatePriorToCurrentPoint argument of fmi2DoStep (true, as the fmpy
    /// master, unless states are restored later: branch mode).
    pub no_set_prior: bool,
    /// Run the FMUs as Model Exchange with this solver ([`cosim::MeLoop`]) instead of as
    /// Co-Simulation.
    pub model_exchange: Option<MeOptions>,
    /// The FMI version of the FMUs: 2, or 3 (Co-Simulation, held couplings only).
    pub fmi: u32,
    /// FMI 3.0: the plant's cycle boundary through its input clock `cycle_reset` (Event Mode)
    /// instead of its Int32 `cycle`.
    pub plant_clock: bool,
    /// FMI 3.0: the cycle boundary through clocks: the cycle counter's output clock
    /// `cycle_tick` raises the input clocks `cycle_reset` of the plant and the controller
    /// ([`cosim::Loop::use_clocks`]; it includes `plant_clock`).
    pub clocks: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            progress: true,
            fmu_logging: false,
            no_set_prior: true,
            model_exchange: None,
            fmi: 2,
            plant_clock: false,
            clocks: false,
        }
    }
}

/// What an FMI 3.0 run cannot do, refused before anything is loaded (the messages of
/// `em_mes.master.check_fmi`), and what needs FMI 3.0.
pub fn check_fmi(scenario: &Scenario, opts: &Options) -> Result<()> {
    match opts.fmi {
        2 if opts.plant_clock => Err(
            "--plant-clock: the plant's clock cycle_reset is FMI 3.0's: it needs --fmi 3".into(),
        ),
        2 if opts.clocks => Err(
            "--clocks: the cycle counter's output clock and the input clocks are FMI 3.0's: it needs --fmi 3"
                .into(),
        ),
        2 => Ok(()),
        3 if opts.model_exchange.is_some() && (opts.plant_clock || opts.clocks) => Err(
            "--plant-clock and --clocks are for Co-Simulation: the Model Exchange loop passes the cycle \
             through the Int32 cycle of both FMUs"
                .into(),
        ),
        // Model Exchange passes u continuously: no coupling is used, none is refused (as
        // `em_mes.master.check_fmi`).
        3 if opts.model_exchange.is_some() => Ok(()),
        3 if scenario.coupling == Coupling::Derivatives => Err(
            "coupling \"derivatives\" needs fmi2SetRealInputDerivatives, which FMI 3.0 does not \
             have (no fmi3SetInputDerivatives): with FMI 3.0 use coupling \"held\" (plant first, \
             u held) or \"jacobi\" (--coupling held)"
                .into(),
        ),
        3 => Ok(()),
        other => Err(format!("FMI version {other} is not 2 or 3").into()),
    }
}

/// An FMU of another FMI version than the run's, refused by path.
pub fn check_version(fmu: &Path, fmi: u32) -> Result<()> {
    let found = fmi_version(fmu)?;
    if found != fmi {
        return Err(format!(
            "{} is an FMI {found}.0 FMU, but the run is FMI {fmi} (--fmi {found})",
            fmu.display()
        )
        .into());
    }
    Ok(())
}

/// What the Model Exchange solver did in a run (run.json).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MeReport {
    pub options: MeOptions,
    pub stats: MeStats,
}

/// The loop of the native master.
pub type NativeLoop<'a> = Loop<Imported<'a>, Imported<'a>>;

/// Instantiate both FMUs ("plant", "controller"), set the scenario's parameters and
/// initialize the loop.
pub fn initialize<'a>(
    plant: &'a FmuLib,
    controller: &'a FmuLib,
    scenario: &'a Scenario,
    opts: &Options,
) -> Result<NativeLoop<'a>> {
    let mut p = plant.instantiate("plant", opts.fmu_logging)?;
    let mut c = controller.instantiate("controller", opts.fmu_logging)?;
    p.no_set_prior = opts.no_set_prior;
    c.no_set_prior = opts.no_set_prior;
    Loop::initialize(
        p,
        c,
        scenario.plant_parameters(),
        scenario.controller_parameters(),
        scenario.step_size,
        scenario.coupling,
    )
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Timing {
    pub macro_steps: u64,
    pub loop_seconds: f64,
    pub us_per_macro_step: f64,
    pub seconds_per_cycle: f64,
    pub total_seconds: f64,
    pub strict: bool,
    /// Peak resident memory of the process so far (VmHWM) [KiB].
    pub peak_rss_kib: Option<u64>,
    /// 3 for an FMI 3.0 run (absent for FMI 2.0, whose run.json keeps its fields), as the fmpy
    /// master writes it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fmi: Option<u32>,
    /// FMI 3.0: how the plant's cycle boundary went ("Int32 cycle", "clock cycle_reset").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_cycle: Option<String>,
}

impl Timing {
    pub fn of(cycles: usize, macro_steps: u64, loop_seconds: f64, total_seconds: f64) -> Timing {
        Timing {
            macro_steps,
            loop_seconds,
            us_per_macro_step: 1e6 * loop_seconds / macro_steps.max(1) as f64,
            seconds_per_cycle: loop_seconds / cycles.max(1) as f64,
            total_seconds,
            strict: false,
            peak_rss_kib: vm_hwm_kib(),
            fmi: None,
            plant_cycle: None,
        }
    }
}

#[derive(Clone, Debug)]
pub struct RunOutput {
    pub scenario: Scenario,
    pub cycles: Vec<cosim::CycleRow>,
    pub trace: Vec<cosim::TraceRow>,
    pub timing: Timing,
    /// The solver of a Model Exchange run (None: Co-Simulation).
    pub model_exchange: Option<MeReport>,
}

impl RunOutput {
    pub fn q(&self) -> Vec<f64> {
        self.cycles.iter().map(|c| c.q).collect()
    }
}

/// A progress bar over cycles (hidden when stderr is not a terminal).
pub fn progress_bar(total: u64, name: &str, enabled: bool) -> Option<indicatif::ProgressBar> {
    if !enabled {
        return None;
    }
    let bar = indicatif::ProgressBar::new(total);
    let style = indicatif::ProgressStyle::with_template(
        "{prefix} {bar:30} {pos}/{len} cycles [{elapsed_precise}<{eta_precise}] {msg}",
    )
    .expect("valid template");
    bar.set_style(style);
    bar.set_prefix(name.to_string());
    Some(bar)
}

/// Show the cost and the first gain of every finished cycle on `bar`.
pub fn show_progress(recorder: &mut Recorder, bar: &Option<indicatif::ProgressBar>) {
    if let Some(bar) = bar.clone() {
        recorder.on_cycle = Some(Box::new(move |row| {
            bar.set_message(format!(
                "Q={}, K1={}",
                cosim::fmt_g(row.q, 4),
                cosim::fmt_g(row.k1, 4)
            ));
            bar.inc(1);
        }));
    }
}

/// Peak resident set size of this process [KiB] (VmHWM in /proc/self/status).
pub fn vm_hwm_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
}

/// Run `cycles` cycles of `lp` with `recorder`, with a progress bar named `name`.
pub fn run_recorded<P: Slave, C: Slave>(
    lp: &mut Loop<P, C>,
    recorder: &mut Recorder,
    cycles: usize,
    name: &str,
    progress: bool,
) -> Result<f64> {
    let bar = progress_bar(cycles as u64, name, progress);
    show_progress(recorder, &bar);
    let t = Instant::now();
    let r = lp.run_cycles(cycles, recorder);
    let loop_s = t.elapsed().as_secs_f64();
    if let Some(bar) = bar {
        bar.finish();
    }
    recorder.on_cycle = None;
    r.map(|()| loop_s)
}

/// Run the scenario on already loaded FMUs.
pub fn run_loaded(
    plant: &FmuLib,
    controller: &FmuLib,
    scenario: &Scenario,
    opts: &Options,
) -> Result<RunOutput> {
    if let Some(me) = opts.model_exchange {
        return run_me_loaded(plant, controller, scenario, opts, me);
    }
    let t_wall = Instant::now();
    let lp = initialize(plant, controller, scenario, opts)?;
    run_cs(lp, scenario, opts, t_wall)
}

/// The cycles of an initialized Co-Simulation loop, recorded and timed.
fn run_cs<P: Slave, C: Slave>(
    mut lp: Loop<P, C>,
    scenario: &Scenario,
    opts: &Options,
    t_wall: Instant,
) -> Result<RunOutput> {
    let mut rec = Recorder::new(
        &mut lp.controller,
        scenario.record_every,
        &scenario.record_cycles,
    )?;
    let loop_s = run_recorded(
        &mut lp,
        &mut rec,
        scenario.cycles,
        &scenario.name,
        opts.progress,
    )?;
    let n_steps = (scenario.cycles * lp.clock.steps) as u64;
    drop(lp);
    Ok(RunOutput {
        scenario: scenario.clone(),
        cycles: rec.cycles,
        trace: rec.trace,
        timing: Timing::of(
            scenario.cycles,
            n_steps,
            loop_s,
            t_wall.elapsed().as_secs_f64(),
        ),
        model_exchange: None,
    })
}

/// The loop of the native master on FMI 3.0 Co-Simulation FMUs.
pub type Native3Loop<'a> = Loop<Imported3<'a>, Imported3<'a>>;

/// Instantiate both FMI 3.0 FMUs ("plant", "controller"), set the scenario's parameters and
/// initialize the loop, with the plant's boundary through its clock if `opts.plant_clock`.
pub fn initialize3<'a>(
    plant: &'a Fmu3Lib,
    controller: &'a Fmu3Lib,
    scenario: &'a Scenario,
    opts: &Options,
) -> Result<Native3Loop<'a>> {
    initialize3_with(plant, controller, None, scenario, opts)
}

/// [`initialize3`] with the cycle counter of the clock path (`opts.clocks`: required).
pub fn initialize3_with<'a>(
    plant: &'a Fmu3Lib,
    controller: &'a Fmu3Lib,
    counter: Option<&'a Fmu3Lib>,
    scenario: &'a Scenario,
    opts: &Options,
) -> Result<Native3Loop<'a>> {
    check_fmi(
        scenario,
        &Options {
            fmi: 3,
            ..opts.clone()
        },
    )?;
    let mut p = plant.instantiate("plant", opts.fmu_logging)?;
    let mut c = controller.instantiate("controller", opts.fmu_logging)?;
    p.no_set_prior = opts.no_set_prior;
    c.no_set_prior = opts.no_set_prior;
    let mut lp = Loop::initialize(
        p,
        c,
        scenario.plant_parameters(),
        scenario.controller_parameters(),
        scenario.step_size,
        scenario.coupling,
    )?;
    if opts.clocks {
        let counter = counter.ok_or("--clocks needs the cycle counter FMU (cycle_counter.fmu)")?;
        let mut k = counter.instantiate("counter", opts.fmu_logging)?;
        k.no_set_prior = opts.no_set_prior;
        lp.use_clocks(k, cosim::CYCLE_TICK, cosim::CYCLE_RESET)?;
    } else if opts.plant_clock {
        lp.use_plant_clock(cosim::CYCLE_RESET)?;
    }
    Ok(lp)
}

/// run.json's `timing.plant_cycle` of an FMI 3.0 run (the fmpy master's words).
pub fn plant_cycle(opts: &Options) -> &'static str {
    if opts.clocks {
        "clocks cycle_tick -> cycle_reset"
    } else if opts.plant_clock {
        "clock cycle_reset"
    } else {
        "Int32 cycle"
    }
}

/// Run the scenario on already loaded FMI 3.0 FMUs (Co-Simulation).
pub fn run3_loaded(
    plant: &Fmu3Lib,
    controller: &Fmu3Lib,
    scenario: &Scenario,
    opts: &Options,
) -> Result<RunOutput> {
    run3_loaded_with(plant, controller, None, scenario, opts)
}

/// [`run3_loaded`] with the cycle counter of the clock path (`opts.clocks`: required).
pub fn run3_loaded_with(
    plant: &Fmu3Lib,
    controller: &Fmu3Lib,
    counter: Option<&Fmu3Lib>,
    scenario: &Scenario,
    opts: &Options,
) -> Result<RunOutput> {
    let t_wall = Instant::now();
    let lp = initialize3_with(plant, controller, counter, scenario, opts)?;
    let mut out = run_cs(lp, scenario, opts, t_wall)?;
    out.timing.fmi = Some(3);
    out.timing.plant_cycle = Some(plant_cycle(opts).to_string());
    Ok(out)
}

/// The loop of the native master on the FMUs as Model Exchange.
pub type NativeMeLoop<'a> = MeLoop<Imported<'a>, Imported<'a>>;

/// Instantiate both FMUs as Model Exchange, set the scenario's parameters and initialize the
/// Model Exchange loop (the scenario's step_size and coupling do not apply: no communication
/// step).
pub fn initialize_me<'a>(
    plant: &'a FmuLib,
    controller: &'a FmuLib,
    scenario: &'a Scenario,
    opts: &Options,
    me: MeOptions,
) -> Result<NativeMeLoop<'a>> {
    let p = plant.instantiate_me("plant", opts.fmu_logging)?;
    let c = controller.instantiate_me("controller", opts.fmu_logging)?;
    me_loop(p, c, scenario, me)
}

/// The Model Exchange loop of two instances with the scenario's parameters. The master's
/// coupling is a Co-Simulation matter: the scenario may name it for the controller, whose
/// Model Exchange ignores it.
fn me_loop<S: cosim::MeSlave>(
    p: S,
    c: S,
    scenario: &Scenario,
    me: MeOptions,
) -> Result<MeLoop<S, S>> {
    MeLoop::initialize(
        p,
        c,
        scenario.plant_parameters(),
        scenario.controller_parameters(),
        me,
    )
}

/// The scenario through the FMUs as Model Exchange: cycles.csv as in Co-Simulation, trace
/// rows at the Co-Simulation trace's instants (every record_every·step_size seconds).
pub fn run_me_loaded(
    plant: &FmuLib,
    controller: &FmuLib,
    scenario: &Scenario,
    opts: &Options,
    me: MeOptions,
) -> Result<RunOutput> {
    let t_wall = Instant::now();
    let lp = initialize_me(plant, controller, scenario, opts, me)?;
    run_me(lp, scenario, opts, me, t_wall)
}

/// The loop of the native master on FMI 3.0 FMUs as Model Exchange.
pub type Native3MeLoop<'a> = MeLoop<Imported3<'a>, Imported3<'a>>;

/// [`initialize_me`] on FMI 3.0 FMUs (fmi3InstantiateModelExchange).
pub fn initialize_me3<'a>(
    plant: &'a Fmu3Lib,
    controller: &'a Fmu3Lib,
    scenario: &'a Scenario,
    opts: &Options,
    me: MeOptions,
) -> Result<Native3MeLoop<'a>> {
    let p = plant.instantiate_me("plant", opts.fmu_logging)?;
    let c = controller.instantiate_me("controller", opts.fmu_logging)?;
    me_loop(p, c, scenario, me)
}

/// [`run_me_loaded`] on FMI 3.0 FMUs: the same loop, the FMI 3.0 Model Exchange calls.
pub fn run_me3_loaded(
    plant: &Fmu3Lib,
    controller: &Fmu3Lib,
    scenario: &Scenario,
    opts: &Options,
    me: MeOptions,
) -> Result<RunOutput> {
    let t_wall = Instant::now();
    let lp = initialize_me3(plant, controller, scenario, opts, me)?;
    let mut out = run_me(lp, scenario, opts, me, t_wall)?;
    out.timing.fmi = Some(3);
    Ok(out)
}

/// The Model Exchange loop `lp` (initialized) through the scenario.
fn run_me<P: cosim::MeSlave, C: cosim::MeSlave>(
    mut lp: MeLoop<P, C>,
    scenario: &Scenario,
    opts: &Options,
    me: MeOptions,
    t_wall: Instant,
) -> Result<RunOutput> {
    let mut rec = Recorder::new(
        &mut lp.controller,
        scenario.record_every,
        &scenario.record_cycles,
    )?;
    let bar = progress_bar(scenario.cycles as u64, &scenario.name, opts.progress);
    show_progress(&mut rec, &bar);
    lp.recorder = Some(rec);
    lp.record_dt =
        (scenario.record_every > 0).then_some(scenario.record_every as f64 * scenario.step_size);
    let t = Instant::now();
    let r = lp.run_cycles(scenario.cycles);
    let loop_s = t.elapsed().as_secs_f64();
    if let Some(bar) = bar {
        bar.finish();
    }
    r?;
    let mut rec = lp
        .recorder
        .take()
        .ok_or_else(|| cosim::Error::master("the Model Exchange loop lost its recorder"))?;
    rec.on_cycle = None;
    let stats = lp.stats;
    drop(lp);
    Ok(RunOutput {
        scenario: scenario.clone(),
        cycles: rec.cycles,
        trace: rec.trace,
        timing: Timing::of(
            scenario.cycles,
            stats.accepted_steps,
            loop_s,
            t_wall.elapsed().as_secs_f64(),
        ),
        model_exchange: Some(MeReport { options: me, stats }),
    })
}

/// The FMUs of the project in dist/ (FMI 2.0) or dist/fmi3/ (FMI 3.0).
pub fn default_fmus_of(fmi: u32) -> (PathBuf, PathBuf) {
    let mut dist = crate::workspace_root().join("dist");
    if fmi == 3 {
        dist.push("fmi3");
    }
    (
        dist.join("em_actuator.fmu"),
        dist.join("mes_controller.fmu"),
    )
}

/// The FMI 2.0 FMUs of the project in dist/.
pub fn default_fmus() -> (PathBuf, PathBuf) {
    default_fmus_of(2)
}

/// Load both FMUs (of `opts.fmi`'s version) and run the scenario.
pub fn run(
    scenario: &Scenario,
    plant_fmu: &Path,
    controller_fmu: &Path,
    opts: &Options,
) -> Result<(RunOutput, FmuInfo)> {
    check_fmi(scenario, opts)?;
    for fmu in [plant_fmu, controller_fmu] {
        check_version(fmu, opts.fmi)?;
    }
    if opts.fmi == 3 {
        let plant = Fmu3Lib::load(plant_fmu)?;
        let controller = Fmu3Lib::load(controller_fmu)?;
        if let Some(me) = opts.model_exchange {
            let out = run_me3_loaded(&plant, &controller, scenario, opts, me)?;
            return Ok((out, FmuInfo::of(&plant, &controller)));
        }
        // The clock path's counter: beside the plant (dist/fmi3/cycle_counter.fmu).
        let counter = if opts.clocks {
            let path = plant_fmu.with_file_name("cycle_counter.fmu");
            check_version(&path, 3)?;
            Some(Fmu3Lib::load(&path)?)
        } else {
            None
        };
        let out = run3_loaded_with(&plant, &controller, counter.as_ref(), scenario, opts)?;
        return Ok((out, FmuInfo::of(&plant, &controller)));
    }
    let plant = FmuLib::load(plant_fmu)?;
    let controller = FmuLib::load(controller_fmu)?;
    let out = run_loaded(&plant, &controller, scenario, opts)?;
    Ok((out, FmuInfo::of(&plant, &controller)))
}
