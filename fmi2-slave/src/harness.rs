//! A fuzz harness through the C ABI, for any [`Model`]: seeded random call sequences over the
//! FMI 2.0 functions with random (often illegal) arguments and serialized FMU states, some
//! honest, some tampered with. Each FMU's tests run it (`tests/fuzz.rs` of each model crate)
//! with a fixed seed and budget; `FUZZ_SEED` and `FUZZ_CASES` run it longer (docs/results.md: the full-size command and its counts).
//!
//! Invariants checked after every call:
//! - no panic reaches the instance (a caught panic logs "internal error (panic)");
//! - no call runs longer than [`Config::max_call`];
//! - every fmi2Error is logged with a reason (a message of status Error during the call);
//! - every fmi2Error puts the instance in the Error state (the harness's model of the state
//!   machine; a refused fmi2DeSerializeFMUstate too, FMI 2.0.5 §2.1.3), where nothing that
//!   changes the simulation is accepted (doStep, the setters of any length, the mode changes);
//! - every Real a getter returns with fmi2OK is finite (fmi2GetReal, the output derivatives,
//!   and in Model Exchange the states, derivatives, event indicators and nominals, these > 0);
//! - Model Exchange (half the cases of a model that declares it, instantiated as
//!   fmi2ModelExchange; the ME functions are called on Co-Simulation instances too, where they
//!   must be refused, as the Co-Simulation functions on a Model Exchange instance): the mode changes, fmi2SetTime, fmi2SetContinuousStates and
//!   fmi2CompletedIntegratorStep with random and illegal arguments, explicit Euler steps the way
//!   an importer's integrator takes them, and a next event time, when defined, finite;
//! - an honest serialized state is accepted, and continues in a fresh instance exactly like
//!   the instance it was saved from; a tampered one that is accepted continues without
//!   breaking any of the above;
//! - a state with what no honest one has (an unknown field holding a deep array, a long
//!   string or a number; a value in an unused slot; more bytes than the bound, whitespace or a
//!   string) is refused;
//! - a state saved past initialization with no input set since the step (or with the outputs
//!   recomputed for those set since), one number or boolean of its model changed, that is
//!   accepted answers every Real output and output derivative exactly as the state it was made
//!   from (no derived value restored as given).
//!
//! One concern in one file (about 850 lines formatted): the call generator, the invariants and
//! the state tampering read together.

use std::collections::BTreeMap;
use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use crate::ffi::{
    self, Fmi2CallbackFunctions, Fmi2Component, Fmi2FmuState, Fmi2Logger, Fmi2String,
};
use crate::variables::{Causality, VarType};
use crate::{Model, Status};

/// How much to fuzz.
#[derive(Clone, Debug)]
pub struct Config {
    pub seed: u64,
    pub cases: usize,
    /// Calls per case: uniformly in this range.
    pub calls: (usize, usize),
    /// The longest any one call may take.
    pub max_call: Duration,
}

/// The cases each FMU's fuzz test runs by default (the CI budget), in one place: each case
/// is 60 to 150 random calls, about 4 of them serialized states tampered with. At these
/// counts every FMU gets more than 1 M calls and 10 000 tampered states (README, "Fuzzing").
/// `FUZZ_CASES` overrides them all.
pub const DEFAULT_CASES: &[(&str, usize)] = &[
    ("em_actuator", 15_000),
    ("mes_controller", 8_000),
    ("cycle_counter", 8_000),
];

/// [`DEFAULT_CASES`] of a model (8 000 for a model not listed).
pub fn default_cases<M: Model>() -> usize {
    DEFAULT_CASES
        .iter()
        .find(|(id, _)| *id == M::INFO.model_identifier)
        .map_or(8_000, |&(_, n)| n)
}

impl Config {
    /// The CI budget, or `FUZZ_SEED` / `FUZZ_CASES` from the environment.
    pub fn from_env(default_cases: usize) -> Config {
        let var = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<u64>().ok());
        Config {
            seed: var("FUZZ_SEED").unwrap_or(0x5eed_f0a1),
            cases: var("FUZZ_CASES").map_or(default_cases, |n| n as usize),
            calls: (60, 150),
            max_call: Duration::from_secs(2),
        }
    }
}

/// What a run did, by kind.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub cases: usize,
    /// Cases instantiated as fmi2ModelExchange.
    pub me_cases: usize,
    /// Calls of the 10 Model Exchange functions (on instances of either interface).
    pub me_calls: usize,
    pub calls: usize,
    pub by_function: BTreeMap<&'static str, usize>,
    pub errors: usize,
    /// Calls refused while the instance was in the Error state (all of them must be).
    pub refused_in_error: usize,
    pub honest_states: usize,
    pub honest_continued: usize,
    pub tampered_states: usize,
    pub tampered_refused: usize,
    pub tampered_accepted: usize,
    pub slowest_call: Duration,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} cases ({} Model Exchange), {} calls ({} of the Model Exchange functions; {} fmi2Error, each logged; {} \
             refused in the Error state); serialized states: {} honest \
             (all accepted, {} continued bit for bit in a fresh instance), {} tampered ({} refused, {} accepted as \
             consistent states and run on); slowest call {:.1} ms",
            self.cases,
            self.me_cases,
            self.calls,
            self.me_calls,
            self.errors,
            self.refused_in_error,
            self.honest_states,
            self.honest_continued,
            self.tampered_states,
            self.tampered_refused,
            self.tampered_accepted,
            self.slowest_call.as_secs_f64() * 1e3
        )
    }
}

/// The log of one instance (the logger's environment).
#[derive(Default)]
pub struct Recorder {
    pub messages: Mutex<Vec<(c_int, String)>>,
}

unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

/// `fmi2CallbackLogger` is C-variadic, which stable Rust cannot define: this has its five fixed
/// parameters and is called through the variadic pointer type. The layer passes no variadic
/// arguments (its messages are pre-formatted), and on the supported targets' C calling
/// conventions the fixed arguments of a variadic call are passed as for a non-variadic one.
unsafe extern "C" fn record(
    env: *mut c_void,
    _instance: Fmi2String,
    status: c_int,
    _category: Fmi2String,
    message: Fmi2String,
) {
    if let Some(rec) = (env as *const Recorder).as_ref() {
        if let Ok(mut m) = rec.messages.lock() {
            m.push((status, text(message)));
        }
    }
}

/// The recording logger as the FMU's callback type.
pub fn logger() -> Fmi2Logger {
    type Fixed = unsafe extern "C" fn(*mut c_void, Fmi2String, c_int, Fmi2String, Fmi2String);
    // SAFETY: see `record`.
    unsafe { std::mem::transmute::<Fixed, Fmi2Logger>(record) }
}

/// Callbacks that record into `rec` (which must outlive the instance).
pub fn callbacks(rec: &Recorder) -> Fmi2CallbackFunctions {
    Fmi2CallbackFunctions {
        logger: Some(logger()),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: rec as *const Recorder as *mut c_void,
    }
}

/// splitmix64: a small deterministic generator (no dependency). Shared with the FMI 3.0
/// harness (`fmi3_slave::harness`), as are [`STEPS`], [`WILD`], [`tamper`] and
/// [`tamper_structure_within`].
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
    pub fn chance(&mut self, p: f64) -> bool {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 <= p
    }
    pub fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[self.below(xs.len())]
    }
}

/// Step sizes: mostly the loop's, some illegal (0, negative, NaN, infinite, huge).
pub const STEPS: [f64; 11] = [
    1e-5,
    1e-5,
    5e-5,
    1e-4,
    1e-6,
    1e-3,
    0.0,
    -1e-5,
    f64::NAN,
    f64::INFINITY,
    1e300,
];
/// Values for any Real argument: ordinary, extreme and non-finite.
pub const WILD: [f64; 12] = [
    0.0,
    -1.0,
    1.0,
    1e-300,
    1e308,
    -1e308,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    3.9,
    1e-5,
    2.0,
];

/// One instance under test with its log and what the harness knows of it.
struct Subject<'a, M: Model> {
    c: Fmi2Component,
    rec: &'a Recorder,
    /// A call returned fmi2Error (or Fatal) and nothing since recovered it.
    in_error: bool,
    /// The communication point after the last successful doStep (or the start time).
    t: f64,
    stepping: bool,
    /// Instantiated as fmi2ModelExchange.
    me: bool,
    states: Vec<Fmi2FmuState>,
    _m: std::marker::PhantomData<M>,
}

fn vrs_of<M: Model>(ty: VarType, f: impl Fn(Causality) -> bool) -> Vec<u32> {
    M::INFO
        .variables
        .iter()
        .filter(|v| v.ty == ty && f(v.causality))
        .map(|v| v.vr)
        .collect()
}

/// The fuzz test of an FMU: [`fuzz`] with [`Config::from_env`], the report printed; panics
/// naming the broken invariant, or if the run did not reach what it is for (honest states
/// continued, tampered ones refused, calls refused in the Error state).
pub fn check<M: Model>(what: &str) -> Report {
    let cfg = Config::from_env(default_cases::<M>());
    let report = fuzz::<M>(&cfg).unwrap_or_else(|e| panic!("{what}: {e}"));
    println!("{what}: {report}");
    assert_eq!(report.cases, cfg.cases);
    assert!(
        report.honest_continued > 0 && report.tampered_refused > 0 && report.refused_in_error > 0,
        "{what}: {report}"
    );
    assert!(
        report.me_calls > 0 && (M::MODEL_EXCHANGE.is_none() || report.me_cases > 0),
        "{what}: the Model Exchange surface was not reached: {report}"
    );
    report
}

/// Run `run` on the cases `0..cases` shared out over the machine's cores (one contiguous range
/// per thread, in order); the first error, else every range's result in order. A panic in a
/// range is resumed here. The fuzz harnesses of both layers share it.
pub fn over_cores<R: Send>(
    cases: usize,
    run: impl Fn(std::ops::Range<usize>) -> Result<R, String> + Sync,
) -> Result<Vec<R>, String> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, cases.max(1));
    let chunk = cases.div_ceil(threads);
    let run = &run;
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|k| {
                let range = (k * chunk).min(cases)..((k + 1) * chunk).min(cases);
                scope.spawn(move || run(range))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
            })
            .collect()
    })
}

/// Fuzz `M` with `cfg`; Err names the invariant, the case and the call (reproduce with the seed).
/// The cases are independent (each is seeded by its number), so they are shared out over the
/// machine's cores, one instance per thread at a time; the report is the same whatever the
/// number of threads, except `slowest_call`.
pub fn fuzz<M: Model>(cfg: &Config) -> Result<Report, String> {
    let mut report = Report::default();
    for part in over_cores(cfg.cases, |cases| fuzz_cases::<M>(cfg, cases))? {
        report.add(part);
    }
    Ok(report)
}

impl Report {
    fn add(&mut self, o: Report) {
        self.cases += o.cases;
        self.me_cases += o.me_cases;
        self.me_calls += o.me_calls;
        self.calls += o.calls;
        for (f, n) in o.by_function {
            *self.by_function.entry(f).or_default() += n;
        }
        self.errors += o.errors;
        self.refused_in_error += o.refused_in_error;
        self.honest_states += o.honest_states;
        self.honest_continued += o.honest_continued;
        self.tampered_states += o.tampered_states;
        self.tampered_refused += o.tampered_refused;
        self.tampered_accepted += o.tampered_accepted;
        self.slowest_call = self.slowest_call.max(o.slowest_call);
    }
}

fn fuzz_cases<M: Model>(cfg: &Config, cases: std::ops::Range<usize>) -> Result<Report, String> {
    let mut report = Report::default();
    let guid = CString::new(crate::instance::guid_of::<M>()).expect("guid");
    let name = CString::new("fuzz").expect("name");
    for case in cases {
        let mut rng = Rng(cfg.seed ^ (case as u64).wrapping_mul(0x2545_f491_4f6c_dd1d));
        let rec = Recorder::default();
        let cb = callbacks(&rec);
        let logging = rng.chance(0.5) as c_int;
        let me = M::MODEL_EXCHANGE.is_some() && rng.chance(0.5);
        let c = unsafe {
            ffi::instantiate::<M>(
                name.as_ptr(),
                if me { 0 } else { 1 },
                guid.as_ptr(),
                null(),
                &cb,
                0,
                logging,
            )
        };
        if c.is_null() {
            return Err(format!(
                "case {case}: fmi2Instantiate with the right GUID returned NULL"
            ));
        }
        let mut s = Subject::<M> {
            c,
            rec: &rec,
            in_error: false,
            t: 0.0,
            stepping: false,
            me,
            states: vec![],
            _m: std::marker::PhantomData,
        };
        if rng.chance(0.8) {
            // Most cases start the way a master does, so that the random calls also reach Step
            // Mode (the initial inputs are the start values).
            s.initialize(cfg, &mut report)
                .map_err(|e| format!("seed {:#x} case {case}: {e}", cfg.seed))?;
        }
        let n = cfg.calls.0 + rng.below(cfg.calls.1 - cfg.calls.0 + 1);
        for k in 0..n {
            s.call(&mut rng, cfg, &mut report)
                .map_err(|e| format!("seed {:#x} case {case} call {k}: {e}", cfg.seed))?;
        }
        for mut st in std::mem::take(&mut s.states) {
            unsafe { ffi::free_fmu_state::<M>(c, &mut st) };
        }
        unsafe { ffi::free_instance::<M>(c) };
        check_no_panic(&rec).map_err(|e| format!("case {case}: {e}"))?;
        report.cases += 1;
        report.me_cases += me as usize;
    }
    Ok(report)
}

/// A caught panic logged into `rec` ("internal error (panic)"), as an Err.
pub fn check_no_panic(rec: &Recorder) -> Result<(), String> {
    let m = rec.messages.lock().map_err(|_| "log poisoned")?;
    match m.iter().find(|(_, t)| t.contains("internal error (panic)")) {
        Some((_, t)) => Err(format!("a panic reached the instance: {t}")),
        None => Ok(()),
    }
}

impl<M: Model> Subject<'_, M> {
    fn errors_logged(&self) -> usize {
        self.rec
            .messages
            .lock()
            .map(|m| {
                m.iter()
                    .filter(|(s, _)| *s >= Status::Error as c_int)
                    .count()
            })
            .unwrap_or(0)
    }

    /// Run one call with the timing, logging and Error-state invariants.
    fn checked(
        &mut self,
        cfg: &Config,
        report: &mut Report,
        function: &'static str,
        changes_simulation: bool,
        call: impl FnOnce(Fmi2Component) -> c_int,
    ) -> Result<c_int, String> {
        let before = self.errors_logged();
        let t0 = Instant::now();
        let status = call(self.c);
        let took = t0.elapsed();
        report.calls += 1;
        *report.by_function.entry(function).or_default() += 1;
        report.me_calls += ME_FUNCTIONS.contains(&function) as usize;
        report.slowest_call = report.slowest_call.max(took);
        if took > cfg.max_call {
            return Err(format!(
                "{function} took {took:?}, more than {:?}",
                cfg.max_call
            ));
        }
        if !(0..=5).contains(&status) {
            return Err(format!("{function} returned status {status}"));
        }
        let other_interface = if self.me {
            CS_ONLY_FUNCTIONS.contains(&function)
        } else {
            ME_FUNCTIONS.contains(&function)
        };
        if other_interface && status < Status::Error as c_int {
            return Err(format!(
                "{function} returned {status} on an instance of the other interface (model exchange: {})",
                self.me
            ));
        }
        if status >= Status::Error as c_int {
            report.errors += 1;
            if self.errors_logged() == before {
                return Err(format!(
                    "{function} returned {status} without logging a reason"
                ));
            }
        }
        if self.in_error && changes_simulation {
            if status < Status::Error as c_int {
                return Err(format!("{function} returned {status} in the Error state"));
            }
            report.refused_in_error += 1;
        }
        if status >= Status::Error as c_int {
            // Every fmi2Error puts the instance in the Error state, a refused serialized state
            // too (FMI 2.0.5 §2.1.3, crate::fmu_state).
            self.in_error = true;
            self.stepping = false;
        }
        Ok(status)
    }

    fn initialize(&mut self, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let ok = self.checked(cfg, r, "fmi2SetupExperiment", true, |c| unsafe {
            ffi::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0)
        })? == 0
            && self.checked(cfg, r, "fmi2EnterInitializationMode", true, |c| unsafe {
                ffi::enter_initialization_mode::<M>(c)
            })? == 0
            && self.checked(cfg, r, "fmi2ExitInitializationMode", true, |c| unsafe {
                ffi::exit_initialization_mode::<M>(c)
            })? == 0;
        if !ok {
            return Err("the start values do not initialize".into());
        }
        if self.me {
            // The event iteration at the start time, then Continuous-Time Mode, as an importer.
            let mut info = blank_event_info();
            let ok = self.checked(cfg, r, "fmi2NewDiscreteStates", true, |c| unsafe {
                ffi::new_discrete_states::<M>(c, &mut info)
            })? == 0
                && self.checked(cfg, r, "fmi2EnterContinuousTimeMode", true, |c| unsafe {
                    ffi::enter_continuous_time_mode::<M>(c)
                })? == 0;
            if !ok {
                return Err("the start values do not reach Continuous-Time Mode".into());
            }
        }
        self.stepping = true;
        self.t = 0.0;
        Ok(())
    }

    /// The Model Exchange calls, on any instance (refused on a Co-Simulation one).
    fn me_call(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let nx = crate::me::nx::<M>();
        let ni = crate::me::ni::<M>();
        let n_of = |rng: &mut Rng, n: usize| {
            if rng.chance(0.85) {
                n
            } else {
                rng.pick(&[0, 1, n + 1, n.saturating_sub(1), 1000])
            }
        };
        match rng.below(6) {
            0 => {
                let t = if rng.chance(0.8) {
                    self.t + rng.pick(&[1e-5, 1e-4, 0.0, 1e-3])
                } else {
                    rng.pick(&[self.t - 1.0, -1.0, f64::NAN, f64::INFINITY, 1e300])
                };
                let st = self.checked(cfg, r, "fmi2SetTime", true, |c| unsafe {
                    ffi::set_time::<M>(c, t)
                })?;
                if st == 0 {
                    self.t = t;
                }
            }
            1 => {
                let n = n_of(rng, nx);
                let mut x = vec![0.0; n.max(nx)];
                if nx > 0 {
                    unsafe { ffi::get_continuous_states::<M>(self.c, x.as_mut_ptr(), nx) };
                }
                for v in x.iter_mut() {
                    if rng.chance(0.2) {
                        *v = rng.pick(&WILD);
                    } else if rng.chance(0.5) {
                        *v *= 1.0 + 1e-3 * (rng.below(21) as f64 - 10.0);
                    }
                }
                let p = if rng.chance(0.03) { null() } else { x.as_ptr() };
                self.checked(cfg, r, "fmi2SetContinuousStates", true, |c| unsafe {
                    ffi::set_continuous_states::<M>(c, p, n)
                })?;
            }
            2 => {
                let which = rng.below(4);
                let n = n_of(rng, if which == 1 { ni } else { nx });
                let mut out = vec![0.0; n];
                let p = if rng.chance(0.03) {
                    null_mut()
                } else {
                    out.as_mut_ptr()
                };
                let (name, st) = match which {
                    0 => (
                        "fmi2GetDerivatives",
                        self.checked(cfg, r, "fmi2GetDerivatives", false, |c| unsafe {
                            ffi::get_derivatives::<M>(c, p, n)
                        })?,
                    ),
                    1 => (
                        "fmi2GetEventIndicators",
                        self.checked(cfg, r, "fmi2GetEventIndicators", false, |c| unsafe {
                            ffi::get_event_indicators::<M>(c, p, n)
                        })?,
                    ),
                    2 => (
                        "fmi2GetContinuousStates",
                        self.checked(cfg, r, "fmi2GetContinuousStates", false, |c| unsafe {
                            ffi::get_continuous_states::<M>(c, p, n)
                        })?,
                    ),
                    _ => (
                        "fmi2GetNominalsOfContinuousStates",
                        self.checked(
                            cfg,
                            r,
                            "fmi2GetNominalsOfContinuousStates",
                            false,
                            |c| unsafe { ffi::get_nominals_of_continuous_states::<M>(c, p, n) },
                        )?,
                    ),
                };
                let bad = if which == 3 {
                    out.iter().any(|x| !(x.is_finite() && *x > 0.0))
                } else {
                    out.iter().any(|x| !x.is_finite())
                };
                if st == 0 && bad {
                    return Err(format!("{name} returned fmi2OK with {out:?}"));
                }
            }
            3 => {
                self.checked(cfg, r, "fmi2EnterEventMode", true, |c| unsafe {
                    ffi::enter_event_mode::<M>(c)
                })?;
                let mut info = blank_event_info();
                let p: *mut ffi::Fmi2EventInfo = if rng.chance(0.05) {
                    null_mut()
                } else {
                    &mut info
                };
                let st = self.checked(cfg, r, "fmi2NewDiscreteStates", true, |c| unsafe {
                    ffi::new_discrete_states::<M>(c, p)
                })?;
                if st == 0 && info.next_event_time_defined != 0 && !info.next_event_time.is_finite()
                {
                    return Err(format!(
                        "fmi2NewDiscreteStates returned nextEventTime {}",
                        info.next_event_time
                    ));
                }
                if rng.chance(0.8) {
                    self.checked(cfg, r, "fmi2EnterContinuousTimeMode", true, |c| unsafe {
                        ffi::enter_continuous_time_mode::<M>(c)
                    })?;
                }
            }
            4 => {
                let (mut enter, mut term) = (0 as c_int, 0 as c_int);
                let p: *mut c_int = if rng.chance(0.03) {
                    null_mut()
                } else {
                    &mut enter
                };
                self.checked(cfg, r, "fmi2CompletedIntegratorStep", true, |c| unsafe {
                    ffi::completed_integrator_step::<M>(c, 1, p, &mut term)
                })?;
            }
            _ => {
                // Explicit Euler steps the way an integrator takes them (the states move).
                let h = rng.pick(&[1e-6, 1e-5, 1e-4]);
                for _ in 0..rng.pick(&[1usize, 5, 20]) {
                    let mut x = vec![0.0; nx];
                    let mut dx = vec![0.0; nx];
                    let ok =
                        self.checked(cfg, r, "fmi2GetContinuousStates", false, |c| unsafe {
                            ffi::get_continuous_states::<M>(c, x.as_mut_ptr(), nx)
                        })? == 0
                            && self.checked(cfg, r, "fmi2GetDerivatives", false, |c| unsafe {
                                ffi::get_derivatives::<M>(c, dx.as_mut_ptr(), nx)
                            })? == 0;
                    if !ok {
                        return Ok(());
                    }
                    if dx.iter().any(|d| !d.is_finite()) {
                        return Err(format!("fmi2GetDerivatives returned fmi2OK with {dx:?}"));
                    }
                    for (v, d) in x.iter_mut().zip(&dx) {
                        *v += h * d;
                    }
                    let t = self.t + h;
                    let (mut enter, mut term) = (0 as c_int, 0 as c_int);
                    let ok = self.checked(cfg, r, "fmi2SetTime", true, |c| unsafe {
                        ffi::set_time::<M>(c, t)
                    })? == 0
                        && self.checked(cfg, r, "fmi2SetContinuousStates", true, |c| unsafe {
                            ffi::set_continuous_states::<M>(c, x.as_ptr(), nx)
                        })? == 0
                        && self.checked(
                            cfg,
                            r,
                            "fmi2CompletedIntegratorStep",
                            true,
                            |c| unsafe {
                                ffi::completed_integrator_step::<M>(c, 1, &mut enter, &mut term)
                            },
                        )? == 0;
                    if !ok {
                        return Ok(());
                    }
                    self.t = t;
                }
                if rng.chance(0.15) {
                    self.honest_state(rng, cfg, r)?;
                }
            }
        }
        Ok(())
    }

    fn call(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        if self.in_error && rng.chance(0.3) {
            // Recover the way FMI 2.0 allows, to spend the calls in every state.
            if self.checked(cfg, r, "fmi2Reset", false, |c| unsafe {
                ffi::reset::<M>(c)
            })? == 0
            {
                self.in_error = false;
                self.stepping = false;
                self.t = 0.0;
                if rng.chance(0.8) {
                    self.initialize(cfg, r)?;
                }
            }
            return Ok(());
        }
        let nvars = M::INFO.variables.len() as u32;
        let reals = vrs_of::<M>(VarType::Real, |_| true);
        let any_vr = |rng: &mut Rng| {
            if rng.chance(0.05) {
                rng.pick(&[nvars, nvars + 7, u32::MAX])
            } else if rng.chance(0.8) && !reals.is_empty() {
                rng.pick(&reals)
            } else {
                rng.below(nvars as usize) as u32
            }
        };
        // The Model Exchange calls: mostly on ME instances, now and then on CS ones.
        if rng.chance(if self.me { 0.45 } else { 0.03 }) {
            return self.me_call(rng, cfg, r);
        }
        match rng.below(24) {
            0 => {
                let (tol, start, stop) = (
                    rng.pick(&WILD),
                    rng.pick(&[0.0, 0.0, 1.0, -1.0, f64::NAN]),
                    rng.pick(&[1.0, 10.0, 0.5, -1.0, f64::NAN]),
                );
                let stop_defined = rng.chance(0.5) as c_int;
                let st = self.checked(cfg, r, "fmi2SetupExperiment", true, |c| unsafe {
                    ffi::setup_experiment::<M>(
                        c,
                        rng.chance(0.3) as c_int,
                        tol,
                        start,
                        stop_defined,
                        stop,
                    )
                })?;
                if st == 0 {
                    self.t = start;
                }
            }
            1 => {
                self.checked(cfg, r, "fmi2EnterInitializationMode", true, |c| unsafe {
                    ffi::enter_initialization_mode::<M>(c)
                })?;
            }
            2 | 3 => {
                let st = self.checked(cfg, r, "fmi2ExitInitializationMode", true, |c| unsafe {
                    ffi::exit_initialization_mode::<M>(c)
                })?;
                self.stepping |= st == 0;
            }
            4..=7 => {
                let h = if rng.chance(0.8) {
                    1e-5
                } else {
                    rng.pick(&STEPS)
                };
                let tc = if rng.chance(0.9) {
                    self.t
                } else {
                    rng.pick(&[self.t + 1.0, -1.0, f64::NAN, self.t + 0.5 * h])
                };
                let st = self.checked(cfg, r, "fmi2DoStep", true, |c| unsafe {
                    ffi::do_step::<M>(c, tc, h, 1)
                })?;
                if st == 0 {
                    self.t = tc + h;
                    if rng.chance(0.15) {
                        self.honest_state(rng, cfg, r)?;
                    }
                }
                if st == Status::Discard as c_int {
                    self.stepping = false;
                }
            }
            8 | 9 => {
                let n = rng.pick(&[0usize, 1, 1, 2, 4]);
                let inputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Input);
                let vrs: Vec<c_uint> = (0..n)
                    .map(|_| {
                        if !inputs.is_empty() && rng.chance(0.7) {
                            rng.pick(&inputs)
                        } else {
                            any_vr(rng)
                        }
                    })
                    .collect();
                let vals: Vec<f64> = (0..n)
                    .map(|_| {
                        if rng.chance(0.6) {
                            1e-5 * (1.0 + rng.below(100) as f64)
                        } else {
                            rng.pick(&WILD)
                        }
                    })
                    .collect();
                self.checked(cfg, r, "fmi2SetReal", true, |c| unsafe {
                    ffi::set_real::<M>(c, vrs.as_ptr(), n, vals.as_ptr())
                })?;
            }
            10 => {
                let n = rng.pick(&[0usize, 1, 2]);
                let vrs: Vec<c_uint> = (0..n).map(|_| any_vr(rng)).collect();
                let vals: Vec<c_int> = (0..n)
                    .map(|_| rng.pick(&[0, 1, 2, 3, -1, i32::MAX, i32::MIN, 7]))
                    .collect();
                self.checked(cfg, r, "fmi2SetInteger", true, |c| unsafe {
                    ffi::set_integer::<M>(c, vrs.as_ptr(), n, vals.as_ptr())
                })?;
            }
            11 => {
                let vrs = [any_vr(rng)];
                let vals = [rng.pick(&[0, 1, 2, -7])];
                self.checked(cfg, r, "fmi2SetBoolean", true, |c| unsafe {
                    ffi::set_boolean::<M>(c, vrs.as_ptr(), 1, vals.as_ptr())
                })?;
            }
            12..=14 => {
                let n = rng.pick(&[1usize, 3, 8]);
                let vrs: Vec<c_uint> = (0..n).map(|_| any_vr(rng)).collect();
                let mut out = vec![0.0; n];
                let st = self.checked(cfg, r, "fmi2GetReal", false, |c| unsafe {
                    ffi::get_real::<M>(c, vrs.as_ptr(), n, out.as_mut_ptr())
                })?;
                if st == 0 && !out.iter().all(|x| x.is_finite()) {
                    return Err(format!("fmi2GetReal({vrs:?}) returned fmi2OK with {out:?}"));
                }
                let mut i = [0 as c_int];
                self.checked(cfg, r, "fmi2GetInteger", false, |c| unsafe {
                    ffi::get_integer::<M>(c, vrs.as_ptr(), 1, i.as_mut_ptr())
                })?;
            }
            15 => {
                let vrs = [any_vr(rng)];
                let orders = [rng.pick(&[1, 2, 3, 0, -1])];
                let vals = [rng.pick(&WILD)];
                self.checked(cfg, r, "fmi2SetRealInputDerivatives", true, |c| unsafe {
                    ffi::set_real_input_derivatives::<M>(
                        c,
                        vrs.as_ptr(),
                        1,
                        orders.as_ptr(),
                        vals.as_ptr(),
                    )
                })?;
                let mut out = [0.0];
                let st =
                    self.checked(cfg, r, "fmi2GetRealOutputDerivatives", false, |c| unsafe {
                        ffi::get_real_output_derivatives::<M>(
                            c,
                            vrs.as_ptr(),
                            1,
                            orders.as_ptr(),
                            out.as_mut_ptr(),
                        )
                    })?;
                if st == 0 && !out[0].is_finite() {
                    return Err(format!(
                        "fmi2GetRealOutputDerivatives returned fmi2OK with {}",
                        out[0]
                    ));
                }
            }
            16 => {
                let mut st: Fmi2FmuState = null_mut();
                if self.checked(cfg, r, "fmi2GetFMUstate", false, |c| unsafe {
                    ffi::get_fmu_state::<M>(c, &mut st)
                })? == 0
                {
                    self.states.push(st);
                }
            }
            17 => {
                if let Some(&st) = self.states.get(rng.below(self.states.len().max(1))) {
                    let status = self.checked(cfg, r, "fmi2SetFMUstate", false, |c| unsafe {
                        ffi::set_fmu_state::<M>(c, st)
                    })?;
                    if status == 0 {
                        // The saved state's own situation: unknown here; be conservative.
                        self.in_error = false;
                        self.stepping = false;
                    }
                }
            }
            18 => self.tampered_state(rng, cfg, r)?,
            19 => {
                let st = self.checked(cfg, r, "fmi2Reset", false, |c| unsafe {
                    ffi::reset::<M>(c)
                })?;
                if st == 0 {
                    self.in_error = false;
                    self.stepping = false;
                    self.t = 0.0;
                }
            }
            20 => {
                self.checked(cfg, r, "fmi2Terminate", true, |c| unsafe {
                    ffi::terminate::<M>(c)
                })?;
            }
            21 => {
                let mut v = 0 as c_int;
                let kind = rng.pick(&[0, 1, 2, 3, 9, -1]);
                self.checked(cfg, r, "fmi2GetStatus", false, |c| unsafe {
                    ffi::get_status::<M>(c, kind, &mut v)
                })?;
                let mut x = 0.0;
                self.checked(cfg, r, "fmi2GetRealStatus", false, |c| unsafe {
                    ffi::get_real_status::<M>(c, kind, &mut x)
                })?;
                let mut b = 0 as c_int;
                self.checked(cfg, r, "fmi2GetBooleanStatus", false, |c| unsafe {
                    ffi::get_boolean_status::<M>(c, kind, &mut b)
                })?;
            }
            22 => {
                let cats = [CString::new(rng.pick(&[
                    "logEvents",
                    "logAll",
                    "logCalls",
                    "nonsense",
                    "logStatusError",
                ]))
                .expect("c")];
                let ptrs: Vec<Fmi2String> = cats.iter().map(|c| c.as_ptr()).collect();
                let n = rng.below(2);
                self.checked(cfg, r, "fmi2SetDebugLogging", false, |c| unsafe {
                    ffi::set_debug_logging::<M>(c, rng.chance(0.5) as c_int, n, ptrs.as_ptr())
                })?;
            }
            _ => {
                self.checked(cfg, r, "fmi2CancelStep", false, |c| unsafe {
                    ffi::cancel_step::<M>(c)
                })?;
                self.checked(cfg, r, "fmi2GetDirectionalDerivative", false, |c| unsafe {
                    ffi::get_directional_derivative::<M>(c)
                })?;
            }
        }
        Ok(())
    }

    fn serialized(&mut self, cfg: &Config, r: &mut Report) -> Result<Option<Vec<u8>>, String> {
        let mut st: Fmi2FmuState = null_mut();
        if self.checked(cfg, r, "fmi2GetFMUstate", false, |c| unsafe {
            ffi::get_fmu_state::<M>(c, &mut st)
        })? != 0
        {
            return Ok(None);
        }
        let mut size = 0usize;
        let ok = self.checked(cfg, r, "fmi2SerializedFMUstateSize", false, |c| unsafe {
            ffi::serialized_fmu_state_size::<M>(c, st, &mut size)
        })? == 0;
        let mut bytes = vec![0u8; if ok { size } else { 0 }];
        let ok = ok
            && self.checked(cfg, r, "fmi2SerializeFMUstate", false, |c| unsafe {
                ffi::serialize_fmu_state::<M>(c, st, bytes.as_mut_ptr() as *mut c_char, size)
            })? == 0;
        unsafe { ffi::free_fmu_state::<M>(self.c, &mut st) };
        Ok(ok.then_some(bytes))
    }

    /// A state saved right after a successful doStep: a fresh instance must accept it and
    /// continue bit for bit like this one.
    fn honest_state(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        if self.in_error {
            return Ok(());
        }
        let Some(bytes) = self.serialized(cfg, r)? else {
            return Ok(());
        };
        r.honest_states += 1;
        let rec = Recorder::default();
        let other = Twin::<M>::new(&rec, self.me)?;
        let mut st: Fmi2FmuState = null_mut();
        let status = unsafe {
            ffi::deserialize_fmu_state::<M>(
                other.c,
                bytes.as_ptr() as *const c_char,
                bytes.len(),
                &mut st,
            )
        };
        if status != 0 {
            let why = rec
                .messages
                .lock()
                .map(|m| m.last().map(|x| x.1.clone()))
                .ok()
                .flatten()
                .unwrap_or_default();
            // Where in the JSON, if the parser said so.
            let at = why
                .rsplit("column ")
                .next()
                .and_then(|c| c.trim().parse::<usize>().ok());
            let excerpt = at.map(|c| {
                String::from_utf8_lossy(&bytes[c.saturating_sub(160)..(c + 40).min(bytes.len())])
                    .into_owned()
            });
            return Err(format!(
                "an honest state was refused: {why} {}",
                excerpt.unwrap_or_default()
            ));
        }
        let set = unsafe { ffi::set_fmu_state::<M>(other.c, st) };
        unsafe { ffi::free_fmu_state::<M>(other.c, &mut st) };
        if set != 0 {
            return Err("fmi2SetFMUstate of an honest state failed".into());
        }
        let inputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Input);
        let outputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Output);
        for _ in 0..3 {
            let vals: Vec<f64> = inputs
                .iter()
                .map(|_| 1e-5 * (1.0 + rng.below(50) as f64))
                .collect();
            let mut outs = [vec![0.0; outputs.len()], vec![0.0; outputs.len()]];
            let mut statuses = [0; 3];
            for (k, c) in [self.c, other.c].into_iter().enumerate() {
                unsafe {
                    statuses[0] =
                        ffi::set_real::<M>(c, inputs.as_ptr(), inputs.len(), vals.as_ptr());
                    statuses[1] = if self.me {
                        // Model Exchange: a time ahead, the outputs there (no step of the FMU's own).
                        ffi::set_time::<M>(c, self.t + 1e-5)
                    } else {
                        ffi::do_step::<M>(c, self.t, 1e-5, 1)
                    };
                    statuses[2] = ffi::get_real::<M>(
                        c,
                        outputs.as_ptr(),
                        outputs.len(),
                        outs[k].as_mut_ptr(),
                    );
                }
                if k == 0 && statuses != [0; 3] {
                    // The original itself cannot go on (e.g. the plant discards): nothing to compare.
                    self.in_error |= statuses.iter().any(|&s| s >= Status::Error as c_int);
                    self.stepping = false;
                    return Ok(());
                }
            }
            if outs[0]
                .iter()
                .zip(&outs[1])
                .any(|(a, b)| a.to_bits() != b.to_bits())
            {
                return Err(format!(
                    "a restored honest state continues differently: {:?} vs {:?}",
                    outs[0], outs[1]
                ));
            }
            self.t += 1e-5;
        }
        r.honest_continued += 1;
        Ok(())
    }

    /// A serialized state with one thing changed: refused, or accepted and run on.
    fn tampered_state(
        &mut self,
        rng: &mut Rng,
        cfg: &Config,
        r: &mut Report,
    ) -> Result<(), String> {
        let Some(mut bytes) = self.serialized(cfg, r)? else {
            return Ok(());
        };
        // What the instance answers in the state it was saved in, if a single number or
        // boolean of the model is tampered with in a state past initialization with no input
        // set since the step (or with the outputs recomputed for the inputs set since, by a get
        // that followed): an accepted tampered state must answer the same (every derived value
        // checked against its recomputation, none restored as given).
        let continued = serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .is_some_and(|v| {
                matches!(
                    v.pointer("/snapshot/state").and_then(|s| s.as_str()),
                    Some(
                        "StepComplete"
                            | "StepFailed"
                            | "Terminated"
                            | "EventMode"
                            | "ContinuousTimeMode"
                    )
                ) && (v.pointer("/snapshot/set_since_step") == Some(&serde_json::json!(false))
                    || v.pointer("/snapshot/after_set") == Some(&serde_json::json!(true)))
            });
        let original = if continued {
            self.observables()
        } else {
            vec![]
        };
        let (must_refuse, model_leaf) = if rng.chance(0.25) {
            (Some(tamper_structure::<M>(rng, &mut bytes)), None)
        } else {
            let leaf =
                tamper(rng, &mut bytes).filter(|p| continued && p.starts_with("/snapshot/model/"));
            (None, leaf)
        };
        r.tampered_states += 1;
        let mut st: Fmi2FmuState = null_mut();
        let status = self.checked(cfg, r, "fmi2DeSerializeFMUstate", false, |c| unsafe {
            ffi::deserialize_fmu_state::<M>(
                c,
                bytes.as_ptr() as *const c_char,
                bytes.len(),
                &mut st,
            )
        })?;
        if status != 0 {
            r.tampered_refused += 1;
            return Ok(());
        }
        if let Some(what) = must_refuse {
            return Err(format!(
                "fmi2DeSerializeFMUstate accepted a state with {what} ({} bytes)",
                bytes.len()
            ));
        }
        r.tampered_accepted += 1;
        let set = self.checked(cfg, r, "fmi2SetFMUstate", false, |c| unsafe {
            ffi::set_fmu_state::<M>(c, st)
        })?;
        unsafe { ffi::free_fmu_state::<M>(self.c, &mut st) };
        if set == 0 {
            self.in_error = false;
            self.stepping = false;
            if let Some(path) = model_leaf {
                let restored = self.observables();
                let differ: Vec<String> = restored
                    .iter()
                    .zip(&original)
                    .filter(|(a, b)| a.1.map(f64::to_bits) != b.1.map(f64::to_bits))
                    .map(|(a, b)| format!("{} = {:?} instead of {:?}", a.0, a.1, b.1))
                    .collect();
                if !differ.is_empty() {
                    return Err(format!(
                        "a state with {path} changed was accepted and answers differently (None: refused): {}",
                        differ.join("; ")
                    ));
                }
            }
        }
        Ok(())
    }

    /// Every Real output and its output derivatives up to maxOutputDerivativeOrder, named (None
    /// where the call is refused); read without the harness's bookkeeping.
    fn observables(&self) -> Vec<(String, Option<f64>)> {
        let max = M::INFO.capabilities.max_output_derivative_order as c_int;
        let mut seen = vec![];
        for v in M::INFO
            .variables
            .iter()
            .filter(|v| v.ty == VarType::Real && v.causality == Causality::Output)
        {
            let vr = v.vr;
            let mut x = 0.0;
            let st = unsafe { ffi::get_real::<M>(self.c, &vr, 1, &mut x) };
            seen.push((format!("'{}'", v.name), (st == 0).then_some(x)));
            for order in 1..=max {
                let mut d = 0.0;
                let st = unsafe {
                    ffi::get_real_output_derivatives::<M>(self.c, &vr, 1, &order, &mut d)
                };
                seen.push((
                    format!("the derivative of order {order} of '{}'", v.name),
                    (st == 0).then_some(d),
                ));
            }
        }
        seen
    }
}

/// Add to a serialized state what no honest one has, and return what: a field the state does
/// not have (holding a deeply nested array, a long string or a number) somewhere in it, a value
/// in an unused slot of the value table, or more bytes (whitespace, a string) than a state of
/// `M` may have. Every one must be refused.
fn tamper_structure<M: Model>(rng: &mut Rng, bytes: &mut Vec<u8>) -> &'static str {
    tamper_structure_within::<M>(rng, bytes, crate::fmu_state::max_state_bytes::<M>())
}

/// [`tamper_structure`] for a layer whose states have the size bound `limit` and keep the
/// values of `M`'s table at `/snapshot/values/<slot>/<vr>` (this layer's and FMI 3.0's).
pub fn tamper_structure_within<M: Model>(
    rng: &mut Rng,
    bytes: &mut Vec<u8>,
    limit: usize,
) -> &'static str {
    let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(bytes) else {
        return "bytes that are not JSON";
    };
    let what = match rng.below(6) {
        0..=2 => {
            let mut objects: Vec<String> = vec![];
            collect_objects(&v, String::new(), &mut objects);
            let path = objects[rng.below(objects.len())].clone();
            let (extra, what) = match rng.below(3) {
                0 => (
                    serde_json::Value::String(DEEP.into()),
                    "an unknown field holding a nested array",
                ),
                1 => (
                    serde_json::Value::String("x".repeat(rng.pick(&[10, limit / 8]))),
                    "an unknown field holding a string",
                ),
                _ => (serde_json::json!(1.0), "an unknown field"),
            };
            if let Some(serde_json::Value::Object(m)) = v.pointer_mut(&path) {
                m.insert(rng.pick(&["extra", "x_", "values_"]).to_string(), extra);
            }
            if what.contains("nested") {
                // serde_json does not build a Value that deep: spliced into the text.
                let depth = rng.pick(&[200usize, 10_000, 1_000_000]);
                let deep = "[".repeat(depth) + &"]".repeat(depth);
                let text = serde_json::to_string(&v).unwrap_or_default();
                *bytes = text.replacen(&format!("\"{DEEP}\""), &deep, 1).into_bytes();
                return what;
            }
            what
        }
        3 => {
            // A slot of a variable of another type (the Real slots of a Boolean, ...).
            let vars = M::INFO.variables;
            let var = vars[rng.below(vars.len())];
            let (slot, x) = match var.ty {
                VarType::String => ("real", serde_json::json!(1.5)),
                _ => (
                    "string",
                    serde_json::Value::String("y".repeat(rng.pick(&[1, 1000]))),
                ),
            };
            if let Some(leaf) = v.pointer_mut(&format!("/snapshot/values/{slot}/{}", var.vr)) {
                *leaf = x;
            }
            "a value in an unused slot"
        }
        4 => {
            *bytes = serde_json::to_vec(&v).unwrap_or_default();
            bytes.resize(limit + 1 + rng.below(1000), b' ');
            return "whitespace beyond the size bound";
        }
        _ => {
            if let Some(serde_json::Value::Object(m)) = v.pointer_mut("/snapshot") {
                m.insert("note".into(), serde_json::Value::String("z".repeat(limit)));
            }
            "a string beyond the size bound"
        }
    };
    *bytes = serde_json::to_vec(&v).unwrap_or_default();
    what
}

/// A placeholder for the nested array of [`tamper_structure`].
const DEEP: &str = "nested array placeholder";

fn collect_objects(v: &serde_json::Value, path: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => {
            out.push(path.clone());
            m.iter()
                .for_each(|(k, x)| collect_objects(x, format!("{path}/{k}"), out))
        }
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| collect_objects(x, format!("{path}/{i}"), out)),
        _ => {}
    }
}

/// Change one thing in a serialized state: a number (to a wild value or a nearby one), a
/// boolean, a key removed, or a byte. Returns the path of the number or boolean changed.
pub fn tamper(rng: &mut Rng, bytes: &mut Vec<u8>) -> Option<String> {
    let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(bytes) else {
        return None;
    };
    let mut leaves: Vec<String> = vec![];
    collect(&v, String::new(), &mut leaves);
    if leaves.is_empty() || rng.chance(0.1) {
        let k = rng.below(bytes.len());
        bytes[k] ^= 1 << rng.below(8);
        return None;
    }
    let path = leaves[rng.below(leaves.len())].clone();
    let scalar = v
        .pointer(&path)
        .is_some_and(|x| x.is_number() || x.is_boolean());
    if let Some(leaf) = v.pointer_mut(&path) {
        *leaf = match leaf {
            serde_json::Value::Number(n) => {
                let x = n.as_f64().unwrap_or(0.0);
                let y = match rng.below(4) {
                    0 => rng.pick(&[0.0, -1.0, 1e-300, 1e308, -1e308, 2147483648.0, 0.5]),
                    1 => x * (1.0 + 1e-3),
                    2 => -x,
                    _ => x + 1.0,
                };
                if n.is_f64() {
                    serde_json::json!(y)
                } else {
                    serde_json::json!(y as i64)
                }
            }
            serde_json::Value::Bool(b) => serde_json::Value::Bool(!*b),
            serde_json::Value::String(_) => {
                serde_json::Value::String(rng.pick(&["Error", "StepComplete", "x", ""]).into())
            }
            serde_json::Value::Null => serde_json::json!(1.0),
            _ => serde_json::Value::Null,
        };
    }
    *bytes = serde_json::to_vec(&v).unwrap_or_default();
    scalar.then_some(path)
}

fn collect(v: &serde_json::Value, path: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => m
            .iter()
            .for_each(|(k, x)| collect(x, format!("{path}/{k}"), out)),
        serde_json::Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| collect(x, format!("{path}/{i}"), out)),
        _ => out.push(path),
    }
}

const ME_FUNCTIONS: [&str; 10] = [
    "fmi2EnterEventMode",
    "fmi2NewDiscreteStates",
    "fmi2EnterContinuousTimeMode",
    "fmi2CompletedIntegratorStep",
    "fmi2SetTime",
    "fmi2SetContinuousStates",
    "fmi2GetDerivatives",
    "fmi2GetEventIndicators",
    "fmi2GetContinuousStates",
    "fmi2GetNominalsOfContinuousStates",
];

/// The Co-Simulation-only functions the harness calls (refused on a Model Exchange instance).
const CS_ONLY_FUNCTIONS: [&str; 9] = [
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

fn blank_event_info() -> ffi::Fmi2EventInfo {
    ffi::Fmi2EventInfo {
        new_discrete_states_needed: 0,
        terminate_simulation: 0,
        nominals_of_continuous_states_changed: 0,
        values_of_continuous_states_changed: 0,
        next_event_time_defined: 0,
        next_event_time: 0.0,
    }
}

/// A second instance for the continuation check.
struct Twin<M: Model> {
    c: Fmi2Component,
    _m: std::marker::PhantomData<M>,
}

impl<M: Model> Twin<M> {
    fn new(rec: &Recorder, me: bool) -> Result<Twin<M>, String> {
        let guid = CString::new(crate::instance::guid_of::<M>()).expect("guid");
        let name = CString::new("twin").expect("name");
        let cb = callbacks(rec);
        let ty = if me { 0 } else { 1 };
        let c =
            unsafe { ffi::instantiate::<M>(name.as_ptr(), ty, guid.as_ptr(), null(), &cb, 0, 0) };
        if c.is_null() {
            return Err("fmi2Instantiate of the twin failed".into());
        }
        Ok(Twin {
            c,
            _m: std::marker::PhantomData,
        })
    }
}

impl<M: Model> Drop for Twin<M> {
    fn drop(&mut self) {
        unsafe { ffi::free_instance::<M>(self.c) };
    }
}
