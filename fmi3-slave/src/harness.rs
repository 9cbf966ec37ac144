//! The fuzz harness over the FMI 3.0 C ABI, for any [`Model`]: seeded random call sequences
//! over the FMI 3.0 Co-Simulation and (for a model that offers it, one case in three) Model
//! Exchange functions ([`crate::ffi`], what [`crate::export_fmi3!`]
//! exports) with random (often illegal) arguments and serialized FMU states, honest and
//! tampered. It is `fmi2_slave::harness` for FMI 3.0 and shares its pieces: the configuration
//! and budget ([`Config`], [`DEFAULT_CASES`], `FUZZ_SEED` / `FUZZ_CASES`), the generator, the
//! wild values and step sizes, the recorder of the log and the tampering of serialized states.
//! Each FMU's tests run it (`tests/fuzz3.rs` of each model crate).
//!
//! Invariants checked after every call:
//! - no panic reaches the instance (a caught panic logs "internal error (panic)"), and no call
//!   returns a status outside fmi3OK..fmi3Fatal;
//! - no call runs longer than [`Config::max_call`];
//! - every call that the standard's table ([`crate::standard`], written independently of
//!   [`crate::state`]) forbids in the state the instance is in is answered fmi3Error, and so
//!   is every function this FMU does not offer (configuration, directional and adjoint
//!   derivatives, the variable dependencies, the Model Exchange functions);
//! - every fmi3Error leaves the instance in Terminated (FMI 3.0 has no Error state,
//!   `2_3_common_states.adoc:24`), and every successful mode change reaches the state the
//!   standard names (Initialization Mode, Event Mode or Step Mode by `eventModeUsed`, ...);
//! - every fmi3Error is logged with a reason while the categories of errors are enabled
//!   (`loggingOn`, then as fmi3SetDebugLogging sets them);
//! - every Float64 passed out with fmi3OK is finite (fmi3GetFloat64, fmi3GetOutputDerivatives,
//!   `lastSuccessfulTime` of fmi3DoStep, `nextEventTime` of fmi3UpdateDiscreteStates when
//!   defined);
//! - an honest serialized state is accepted by a fresh instance and continues there exactly
//!   like the instance it was saved from; a tampered one is refused (those with what no honest
//!   one has must be) or accepted and run on under the invariants above.
//!
//! Instantiation: Co-Simulation with `eventModeUsed` true or false, or Model Exchange, with
//! logging on or off; a wrong or NULL instantiation token (for either interface) and Scheduled
//! Execution return NULL. Calls on a NULL or foreign instance pointer are fmi3Error. A Model
//! Exchange case runs the same calls (the Co-Simulation functions among them, which it must
//! refuse) with the importer's integrator in place of fmi3DoStep: fmi3SetTime,
//! fmi3SetContinuousStates, fmi3GetContinuousStates, fmi3GetContinuousStateDerivatives,
//! fmi3GetEventIndicators, fmi3GetNominalsOfContinuousStates, fmi3CompletedIntegratorStep,
//! fmi3EnterContinuousTimeMode and the counts, with wild times, states and array lengths; every
//! Float64 they pass out with fmi3OK must be finite, and an honest state saved after
//! fmi3CompletedIntegratorStep must continue bit for bit in a fresh Model Exchange instance.

use std::collections::BTreeMap;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::time::{Duration, Instant};

use fmi2_slave::harness::{
    check_no_panic, over_cores, tamper, tamper_structure_within, Rng, STEPS, WILD,
};
pub use fmi2_slave::harness::{default_cases, Config, Recorder, DEFAULT_CASES};
use fmi2_slave::{Causality, Model, VarType, Vr};

use crate::ffi::{self, Fmi3Boolean, Fmi3Instance, Fmi3InstanceEnvironment, Fmi3String};
use crate::standard::Row;
use crate::state::{Call, State};

/// What a run did.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub cases: usize,
    /// Cases instantiated with eventModeUsed = true.
    pub event_mode_cases: usize,
    /// Cases instantiated as Model Exchange.
    pub me_cases: usize,
    /// Honest states saved by a Model Exchange instance that continued bit for bit.
    pub me_honest_continued: usize,
    /// Instantiations that must return NULL and did (eventModeUsed = false for an FMU with
    /// clocks, a wrong or NULL token, Model Exchange).
    pub refused_instantiations: usize,
    pub calls: usize,
    pub by_function: BTreeMap<&'static str, usize>,
    pub errors: usize,
    /// Calls the standard's table forbids in the instance's state (all refused).
    pub forbidden_refused: usize,
    /// Calls of functions this FMU does not offer (all refused).
    pub unoffered_refused: usize,
    pub honest_states: usize,
    pub honest_continued: usize,
    pub tampered_states: usize,
    pub tampered_refused: usize,
    pub tampered_accepted: usize,
    /// fmi3DoStep calls that returned eventHandlingNeeded (an output clock ticked), and those
    /// handled in Event Mode with the clock active before fmi3UpdateDiscreteStates and inactive
    /// after it; the others were left pending, and the next fmi3DoStep had to be refused.
    pub output_ticks: usize,
    pub ticks_handled: usize,
    pub slowest_call: Duration,
    /// The function of the slowest call.
    pub slowest_function: &'static str,
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} cases ({} with eventModeUsed, {} Model Exchange; {} instantiations refused as they must be), {} calls ({} fmi3Error, each logged where logging was on; {} forbidden by \
             the standard's table in the instance's state and {} of functions not offered, all refused); serialized \
             states: {} honest (all accepted, {} continued bit for bit in a fresh instance, {} of them Model Exchange), {} tampered ({} refused, \
             {} accepted and run on); {} steps ticked an output clock ({} handled in Event Mode); slowest call {:.1} ms ({})",
            self.cases,
            self.event_mode_cases,
            self.me_cases,
            self.refused_instantiations,
            self.calls,
            self.errors,
            self.forbidden_refused,
            self.unoffered_refused,
            self.honest_states,
            self.honest_continued,
            self.me_honest_continued,
            self.tampered_states,
            self.tampered_refused,
            self.tampered_accepted,
            self.output_ticks,
            self.ticks_handled,
            self.slowest_call.as_secs_f64() * 1e3,
            self.slowest_function
        )
    }
}

impl Report {
    fn add(&mut self, o: Report) {
        self.cases += o.cases;
        self.event_mode_cases += o.event_mode_cases;
        self.me_cases += o.me_cases;
        self.me_honest_continued += o.me_honest_continued;
        self.refused_instantiations += o.refused_instantiations;
        self.calls += o.calls;
        for (f, n) in o.by_function {
            *self.by_function.entry(f).or_default() += n;
        }
        self.errors += o.errors;
        self.forbidden_refused += o.forbidden_refused;
        self.unoffered_refused += o.unoffered_refused;
        self.honest_states += o.honest_states;
        self.honest_continued += o.honest_continued;
        self.tampered_states += o.tampered_states;
        self.tampered_refused += o.tampered_refused;
        self.tampered_accepted += o.tampered_accepted;
        self.output_ticks += o.output_ticks;
        self.ticks_handled += o.ticks_handled;
        if o.slowest_call > self.slowest_call {
            self.slowest_call = o.slowest_call;
            self.slowest_function = o.slowest_function;
        }
    }
}

unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

/// `fmi3LogMessageCallback` recording into the [`Recorder`] that is the instance environment.
unsafe extern "C" fn record(
    env: Fmi3InstanceEnvironment,
    status: c_int,
    _category: Fmi3String,
    message: Fmi3String,
) {
    if let Some(rec) = (env as *const Recorder).as_ref() {
        if let Ok(mut m) = rec.messages.lock() {
            m.push((status, text(message)));
        }
    }
}

const ERROR: c_int = 3;

/// fmi3InstantiateModelExchange with the recorder as environment.
unsafe fn instantiate_me<M: Model>(
    rec: &Recorder,
    token: Fmi3String,
    logging: bool,
) -> Fmi3Instance {
    ffi::instantiate_model_exchange::<M>(
        c"fuzz".as_ptr(),
        token,
        null(),
        0,
        logging as u8,
        rec as *const Recorder as *mut c_void,
        Some(record),
    )
}

/// fmi3InstantiateCoSimulation with the recorder as environment.
unsafe fn instantiate<M: Model>(
    rec: &Recorder,
    token: Fmi3String,
    logging: bool,
    event_mode_used: bool,
) -> Fmi3Instance {
    ffi::instantiate_co_simulation::<M>(
        c"fuzz".as_ptr(),
        token,
        null(),
        0,
        logging as u8,
        event_mode_used as u8,
        0,
        null(),
        0,
        rec as *const Recorder as *mut c_void,
        Some(record),
        None,
    )
}

/// The fuzz test of an FMU: [`fuzz`] with [`Config::from_env`] (the FMI 2.0 harness's budget
/// per FMU), the report printed; panics naming the broken invariant, or if the run did not
/// reach what it is for.
pub fn check<M: Model>(what: &str) -> Report {
    check_with::<M>(what, &[])
}

/// [`check`] with Float64 parameters set to `start` in Instantiated before each
/// initialization (for example a short cycle, so that the random steps reach the cycle
/// boundaries at which an output clock ticks). A model with an output clock must have ticked
/// it, and the harness must have handled ticks in Event Mode.
pub fn check_with<M: Model>(what: &str, start: &'static [(Vr, f64)]) -> Report {
    let cfg = Config::from_env(default_cases::<M>());
    let report = fuzz_with::<M>(&cfg, start).unwrap_or_else(|e| panic!("{what}: {e}"));
    println!("{what} (FMI 3.0): {report}");
    assert_eq!(report.cases, cfg.cases);
    assert!(
        report.honest_continued > 0
            && report.tampered_refused > 0
            && report.tampered_accepted > 0
            && report.forbidden_refused > 0
            && report.unoffered_refused > 0
            && report.event_mode_cases > 0
            && report.refused_instantiations > 0
            && (M::MODEL_EXCHANGE.is_none()
                || (report.me_cases > 0 && report.me_honest_continued > 0))
            && (report.event_mode_cases < report.cases || !M::CLOCKS.is_empty())
            && (!M::CLOCKS.iter().any(|c| c.causality == Causality::Output)
                || (report.output_ticks > report.ticks_handled && report.ticks_handled > 0)),
        "{what}: the run did not reach every part: {report}"
    );
    for f in [
        "fmi3DoStep",
        "fmi3UpdateDiscreteStates",
        "fmi3EnterEventMode",
        "fmi3EnterStepMode",
        "fmi3SetClock",
        "fmi3GetClock",
        "fmi3GetOutputDerivatives",
        "fmi3DeserializeFMUState",
    ]
    .into_iter()
    .chain(M::MODEL_EXCHANGE.iter().flat_map(|_| {
        [
            "fmi3EnterContinuousTimeMode",
            "fmi3SetTime",
            "fmi3SetContinuousStates",
            "fmi3GetContinuousStateDerivatives",
            "fmi3GetEventIndicators",
            "fmi3GetNominalsOfContinuousStates",
            "fmi3CompletedIntegratorStep",
            "fmi3GetNumberOfContinuousStates",
        ]
    })) {
        assert!(
            report.by_function.get(f).is_some_and(|&n| n > 0),
            "{what}: {f} never called: {report}"
        );
    }
    report
}

/// Fuzz `M` with `cfg`; Err names the invariant, the case and the call. The cases are
/// independent (each seeded by its number) and shared out over the machine's cores.
pub fn fuzz<M: Model>(cfg: &Config) -> Result<Report, String> {
    fuzz_with::<M>(cfg, &[])
}

/// [`fuzz`] with the Float64 parameters `start` set before each initialization ([`check_with`]).
pub fn fuzz_with<M: Model>(cfg: &Config, start: &'static [(Vr, f64)]) -> Result<Report, String> {
    let mut report = Report::default();
    for part in over_cores(cfg.cases, |cases| fuzz_cases::<M>(cfg, cases, start))? {
        report.add(part);
    }
    Ok(report)
}

fn fuzz_cases<M: Model>(
    cfg: &Config,
    cases: std::ops::Range<usize>,
    start: &'static [(Vr, f64)],
) -> Result<Report, String> {
    let mut report = Report::default();
    let token = CString::new(crate::instantiation_token::<M>()).expect("token");
    for case in cases {
        // Other streams than the FMI 2.0 harness's for the same seed.
        let mut rng = Rng(cfg.seed ^ 3 ^ (case as u64).wrapping_mul(0x2545_f491_4f6c_dd1d));
        let rec = Recorder::default();
        let logging = rng.chance(0.5);
        // One case in three is Model Exchange (for a model that offers it): the budget of
        // cases is the same as before Model Exchange existed.
        let me = M::MODEL_EXCHANGE.is_some() && rng.below(3) == 0;
        let mut emu = me || rng.chance(0.5);
        if !emu && !M::CLOCKS.is_empty() {
            // An FMU with clocks needs Event Mode (2_3_common_states.adoc:90): NULL, the reason
            // logged; the case goes on with eventModeUsed = true.
            let before = errors_in(&rec);
            let c = unsafe { instantiate::<M>(&rec, token.as_ptr(), logging, false) };
            if !c.is_null() {
                unsafe { ffi::free_instance::<M>(c) };
                return Err(format!(
                    "case {case}: an FMU with clocks was instantiated with eventModeUsed = false"
                ));
            }
            if logging && errors_in(&rec) == before {
                return Err(format!(
                    "case {case}: the refused eventModeUsed = false logged no reason"
                ));
            }
            report.refused_instantiations += 1;
            emu = true;
        }
        if rng.chance(0.05) {
            refused_instantiations::<M>(&rec, logging)
                .map_err(|e| format!("seed {:#x} case {case}: {e}", cfg.seed))?;
            report.refused_instantiations += 4;
        }
        let c = unsafe {
            match me {
                true => instantiate_me::<M>(&rec, token.as_ptr(), logging),
                false => instantiate::<M>(&rec, token.as_ptr(), logging, emu),
            }
        };
        if c.is_null() {
            let log = rec
                .messages
                .lock()
                .map(|m| m.last().map(|x| x.1.clone()))
                .ok()
                .flatten();
            return Err(format!(
                "case {case}: fmi3Instantiate{} with the right token returned NULL (logging {logging}): {}",
                if me { "ModelExchange" } else { "CoSimulation" },
                log.unwrap_or_default()
            ));
        }
        let mut s = Subject::<M> {
            c,
            rec: &rec,
            emu,
            me,
            t: 0.0,
            log_errors: logging,
            log_all: logging,
            states: vec![],
            start,
            _m: std::marker::PhantomData,
        };
        let run = (|| {
            if rng.chance(0.8) {
                s.initialize(cfg, &mut report)?;
            }
            let n = cfg.calls.0 + rng.below(cfg.calls.1 - cfg.calls.0 + 1);
            for k in 0..n {
                s.call(&mut rng, cfg, &mut report)
                    .map_err(|e| format!("call {k}: {e}"))?;
            }
            Ok::<(), String>(())
        })();
        for (mut st, _) in std::mem::take(&mut s.states) {
            unsafe { ffi::free_fmu_state::<M>(c, &mut st) };
        }
        unsafe { ffi::free_instance::<M>(c) };
        run.map_err(|e| format!("seed {:#x} case {case}: {e}", cfg.seed))?;
        check_no_panic(&rec).map_err(|e| format!("case {case}: {e}"))?;
        report.cases += 1;
        report.event_mode_cases += (emu && !me) as usize;
        report.me_cases += me as usize;
    }
    Ok(report)
}

/// A wrong and a NULL instantiation token (Co-Simulation, and Model Exchange where the model
/// offers it, or Model Exchange at all where it does not) and Scheduled Execution: NULL, with
/// the reason logged when logging is on.
fn refused_instantiations<M: Model>(rec: &Recorder, logging: bool) -> Result<(), String> {
    let before = errors_in(rec);
    let wrong = c"{00000000-0000-0000-0000-000000000000}";
    for (what, c) in [
        ("a wrong instantiation token", unsafe {
            instantiate::<M>(rec, wrong.as_ptr(), logging, true)
        }),
        ("a NULL instantiation token", unsafe {
            instantiate::<M>(rec, null(), logging, false)
        }),
        (
            "Model Exchange and a wrong token (or Model Exchange not offered)",
            unsafe {
                let token = CString::new(crate::instantiation_token::<M>()).expect("token");
                match M::MODEL_EXCHANGE {
                    Some(_) => instantiate_me::<M>(rec, wrong.as_ptr(), logging),
                    None => instantiate_me::<M>(rec, token.as_ptr(), logging),
                }
            },
        ),
        (
            "Scheduled Execution",
            ffi::instantiate_other::<M>(
                "fmi3InstantiateScheduledExecution",
                "Scheduled Execution",
                logging as u8,
                rec as *const Recorder as *mut c_void,
                Some(record),
            ),
        ),
    ] {
        if !c.is_null() {
            unsafe { ffi::free_instance::<M>(c) };
            return Err(format!("instantiation with {what} returned an instance"));
        }
    }
    if logging && errors_in(rec) < before + 4 {
        return Err("a refused instantiation logged no reason".into());
    }
    Ok(())
}

fn errors_in(rec: &Recorder) -> usize {
    rec.messages
        .lock()
        .map(|m| m.iter().filter(|(s, _)| *s >= ERROR).count())
        .unwrap_or(0)
}

/// What a successful call must leave the instance in.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Then {
    Same,
    To(State),
    /// The harness does not know (a tampered state restored is checked from its bytes).
    Any,
}

struct Subject<'a, M: Model> {
    c: Fmi3Instance,
    rec: &'a Recorder,
    emu: bool,
    /// A Model Exchange instance (the table's Model Exchange column applies).
    me: bool,
    /// The communication point (Model Exchange: the time set last) after the last successful fmi3DoStep (or the start time).
    t: f64,
    /// Whether logStatusError and logAll are enabled (the harness's model of the categories).
    log_errors: bool,
    log_all: bool,
    /// The FMU states got, with the state of the instance they were got in.
    states: Vec<(*mut c_void, State)>,
    /// Float64 parameters set before each initialization ([`check_with`]).
    start: &'static [(Vr, f64)],
    _m: std::marker::PhantomData<M>,
}

fn vrs_of<M: Model>(ty: VarType, f: impl Fn(Causality) -> bool) -> Vec<Vr> {
    M::INFO
        .variables
        .iter()
        .filter(|v| v.ty == ty && f(v.causality))
        .map(|v| v.vr)
        .collect()
}

/// The state of a live instance of this layer, read from it (the invariants compare it with
/// what the standard says it must be).
unsafe fn state_of<M: Model>(c: Fmi3Instance) -> State {
    (*(c as *mut ffi::Component<M>)).instance.state()
}

/// Whether a live instance has an output clock ticked by its last fmi3DoStep and not yet
/// handled in Event Mode (then fmi3DoStep must be refused).
unsafe fn tick_pending<M: Model>(c: Fmi3Instance) -> bool {
    let i = &(*(c as *mut ffi::Component<M>)).instance;
    i.state() == State::StepMode && i.pending_output_clock().is_some()
}

/// The time of a live instance (after a state is restored, where the next step starts).
unsafe fn time_of<M: Model>(c: Fmi3Instance) -> f64 {
    (*(c as *mut ffi::Component<M>)).instance.time()
}

impl<M: Model> Subject<'_, M> {
    /// Run one call with the invariants: time, status range, the table (`call`: the row, None
    /// for the functions not offered, which must always be refused), Terminated after
    /// fmi3Error, the reason logged, the state reached on success.
    fn checked(
        &mut self,
        cfg: &Config,
        report: &mut Report,
        function: &'static str,
        call: Option<Call>,
        then: Then,
        f: impl FnOnce(Fmi3Instance) -> c_int,
    ) -> Result<c_int, String> {
        let before_state = unsafe { state_of::<M>(self.c) };
        let before = errors_in(self.rec);
        let t0 = Instant::now();
        let status = f(self.c);
        let took = t0.elapsed();
        report.calls += 1;
        *report.by_function.entry(function).or_default() += 1;
        if took > report.slowest_call {
            report.slowest_call = took;
            report.slowest_function = function;
        }
        if took > cfg.max_call {
            return Err(format!(
                "{function} took {took:?}, more than {:?}",
                cfg.max_call
            ));
        }
        if !(0..=4).contains(&status) {
            return Err(format!("{function} returned status {status}"));
        }
        let state = unsafe { state_of::<M>(self.c) };
        match call {
            Some(call) if !Row::of(call).allows(self.me, before_state) => {
                if status != ERROR {
                    return Err(format!(
                        "{function} returned {status} in {} where the standard's table forbids it ({})",
                        before_state.name(),
                        Row::of(call).cite
                    ));
                }
                report.forbidden_refused += 1;
            }
            None => {
                if status != ERROR {
                    return Err(format!("{function}, not offered, returned {status}"));
                }
                report.unoffered_refused += 1;
            }
            _ => {}
        }
        if status >= ERROR {
            report.errors += 1;
            if state != State::Terminated {
                return Err(format!(
                    "{function} returned {status} and left the instance in {}, not Terminated",
                    state.name()
                ));
            }
            if (self.log_errors || self.log_all) && errors_in(self.rec) == before {
                return Err(format!(
                    "{function} returned {status} without logging a reason (logging on)"
                ));
            }
        } else if status <= 1 {
            let expected = match then {
                Then::Same => Some(before_state),
                Then::To(s) => Some(s),
                Then::Any => None,
            };
            if expected.is_some_and(|e| e != state) {
                return Err(format!(
                    "{function} returned {status} from {} and left the instance in {}, not {}",
                    before_state.name(),
                    state.name(),
                    expected.map_or("?", State::name)
                ));
            }
        } else if state != before_state {
            return Err(format!(
                "{function} returned fmi3Discard and moved the instance from {} to {}",
                before_state.name(),
                state.name()
            ));
        }
        Ok(status)
    }

    fn after_init(&self) -> State {
        if self.emu || self.me {
            State::EventMode
        } else {
            State::StepMode
        }
    }

    /// The way a master starts: Initialization Mode at t = 0, out of it, and with Event Mode
    /// the first update and Step Mode.
    fn initialize(&mut self, cfg: &Config, r: &mut Report) -> Result<(), String> {
        for &(vr, x) in self.start {
            let st = self.checked(
                cfg,
                r,
                "fmi3SetFloat64",
                Some(Call::Set),
                Then::Same,
                |c| unsafe { ffi::set_float64::<M>(c, &vr, 1, &x, 1) },
            )?;
            if st != 0 {
                return Err(format!(
                    "the start value {x} of value reference {vr} was refused"
                ));
            }
        }
        let init = Some(Call::EnterInitializationMode);
        let ok = self.checked(
            cfg,
            r,
            "fmi3EnterInitializationMode",
            init,
            Then::To(State::InitializationMode),
            |c| unsafe { ffi::enter_initialization_mode::<M>(c, 0, 0.0, 0.0, 0, 0.0) },
        )? == 0
            && self.checked(
                cfg,
                r,
                "fmi3ExitInitializationMode",
                Some(Call::ExitInitializationMode),
                Then::To(self.after_init()),
                |c| unsafe { ffi::exit_initialization_mode::<M>(c) },
            )? == 0;
        if !ok {
            return Err("the start values do not initialize".into());
        }
        if self.me {
            self.update(cfg, r, false)?;
            self.checked(
                cfg,
                r,
                "fmi3EnterContinuousTimeMode",
                Some(Call::EnterContinuousTimeMode),
                Then::To(State::ContinuousTimeMode),
                |c| unsafe { ffi::enter_continuous_time_mode::<M>(c) },
            )?;
        } else if self.emu {
            self.update(cfg, r, false)?;
            self.checked(
                cfg,
                r,
                "fmi3EnterStepMode",
                Some(Call::EnterStepMode),
                Then::To(State::StepMode),
                |c| unsafe { ffi::enter_step_mode::<M>(c) },
            )?;
        }
        self.t = 0.0;
        Ok(())
    }

    /// fmi3UpdateDiscreteStates, an output pointer NULL now and then.
    fn update(&mut self, cfg: &Config, r: &mut Report, nulls: bool) -> Result<(), String> {
        let mut flags = [0 as Fmi3Boolean; 5];
        let mut next = 0.0f64;
        let which = if nulls { 6 } else { usize::MAX };
        let p = flags.as_mut_ptr();
        let ptr = |k: usize| {
            if k == which {
                null_mut()
            } else {
                unsafe { p.add(k) }
            }
        };
        let (a, b, c2, d, e) = (ptr(0), ptr(1), ptr(2), ptr(3), ptr(4));
        let st = self.checked(
            cfg,
            r,
            "fmi3UpdateDiscreteStates",
            Some(Call::UpdateDiscreteStates),
            Then::Same,
            |c| unsafe { ffi::update_discrete_states::<M>(c, a, b, c2, d, e, &mut next) },
        )?;
        if st == 0 && flags[4] != 0 && !next.is_finite() {
            return Err(format!(
                "fmi3UpdateDiscreteStates returned nextEventTime {next}"
            ));
        }
        Ok(())
    }

    /// fmi3Reset, checked; true if it succeeded (the time is then 0 again).
    fn reset(&mut self, cfg: &Config, r: &mut Report) -> Result<bool, String> {
        let ok = self.checked(
            cfg,
            r,
            "fmi3Reset",
            Some(Call::Reset),
            Then::To(State::Instantiated),
            |c| unsafe { ffi::reset::<M>(c) },
        )? == 0;
        if ok {
            self.t = 0.0;
        }
        Ok(ok)
    }

    fn call(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let state = unsafe { state_of::<M>(self.c) };
        if state == State::Terminated && rng.chance(0.3) {
            // Start again the way FMI 3.0 allows, to spend the calls in every state.
            if self.reset(cfg, r)? && rng.chance(0.8) {
                self.initialize(cfg, r)?;
            }
            return Ok(());
        }
        let nvars = M::INFO.variables.len() as Vr;
        let clocks: Vec<Vr> = M::CLOCKS.iter().map(|k| k.vr).collect();
        let any_vr = |rng: &mut Rng| {
            if rng.chance(0.05) {
                // The independent variable, the first event indicator (or what follows),
                // unknown ones.
                let t = nvars + clocks.len() as Vr;
                rng.pick(&[t, t + 1, nvars + 7, u32::MAX])
            } else if !clocks.is_empty() && rng.chance(0.05) {
                rng.pick(&clocks)
            } else {
                rng.below(nvars as usize) as Vr
            }
        };
        let count = |rng: &mut Rng, n: usize| {
            if rng.chance(0.85) {
                n
            } else {
                rng.pick(&[0, n + 1, n.saturating_sub(1), 3])
            }
        };
        match rng.below(26) {
            0 => {
                let (tol, start) = (rng.pick(&WILD), rng.pick(&[0.0, 0.0, 1.0, -1.0, f64::NAN]));
                let stop = rng.pick(&[1.0, 10.0, 0.5, -1.0, f64::NAN]);
                let (td, sd) = (rng.chance(0.3) as u8, rng.chance(0.5) as u8);
                let st = self.checked(
                    cfg,
                    r,
                    "fmi3EnterInitializationMode",
                    Some(Call::EnterInitializationMode),
                    Then::To(State::InitializationMode),
                    |c| unsafe { ffi::enter_initialization_mode::<M>(c, td, tol, start, sd, stop) },
                )?;
                if st == 0 {
                    self.t = start;
                }
            }
            1 | 2 => {
                let to = self.after_init();
                self.checked(
                    cfg,
                    r,
                    "fmi3ExitInitializationMode",
                    Some(Call::ExitInitializationMode),
                    Then::To(to),
                    |c| unsafe { ffi::exit_initialization_mode::<M>(c) },
                )?;
            }
            3 => {
                self.checked(
                    cfg,
                    r,
                    "fmi3EnterEventMode",
                    Some(Call::EnterEventMode),
                    Then::To(State::EventMode),
                    |c| unsafe { ffi::enter_event_mode::<M>(c) },
                )?;
            }
            4 => self.update(cfg, r, rng.chance(0.1))?,
            5 if self.me && rng.chance(0.7) => {
                self.checked(
                    cfg,
                    r,
                    "fmi3EnterContinuousTimeMode",
                    Some(Call::EnterContinuousTimeMode),
                    Then::To(State::ContinuousTimeMode),
                    |c| unsafe { ffi::enter_continuous_time_mode::<M>(c) },
                )?;
            }
            8..=11 if self.me && rng.chance(0.9) => self.me_call(rng, cfg, r)?,
            5 => {
                self.checked(
                    cfg,
                    r,
                    "fmi3EnterStepMode",
                    Some(Call::EnterStepMode),
                    Then::To(State::StepMode),
                    |c| unsafe { ffi::enter_step_mode::<M>(c) },
                )?;
            }
            6 | 7 => {
                // The clocks: set (input clocks, and others), get.
                let n = rng.pick(&[1usize, 1, 2, 0]);
                let vrs: Vec<Vr> = (0..n)
                    .map(|_| {
                        if !clocks.is_empty() && rng.chance(0.8) {
                            rng.pick(&clocks)
                        } else {
                            any_vr(rng)
                        }
                    })
                    .collect();
                let mut vals: Vec<Fmi3Boolean> = (0..n).map(|_| rng.pick(&[1, 1, 0, 7])).collect();
                let vp = if n > 0 && rng.chance(0.05) {
                    null_mut()
                } else {
                    vals.as_mut_ptr()
                };
                if rng.chance(0.6) {
                    self.checked(
                        cfg,
                        r,
                        "fmi3SetClock",
                        Some(Call::SetClock),
                        Then::Same,
                        |c| unsafe { ffi::set_clock::<M>(c, vrs.as_ptr(), n, vp) },
                    )?;
                } else {
                    self.checked(
                        cfg,
                        r,
                        "fmi3GetClock",
                        Some(Call::GetClock),
                        Then::Same,
                        |c| unsafe { ffi::get_clock::<M>(c, vrs.as_ptr(), n, vp) },
                    )?;
                }
            }
            8..=11 => {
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
                let mut flags = [0 as Fmi3Boolean; 3];
                let mut last = 0.0f64;
                let p = flags.as_mut_ptr();
                let null_at = if rng.chance(0.03) { rng.below(4) } else { 9 };
                let f = |k: usize| {
                    if k == null_at {
                        null_mut()
                    } else {
                        unsafe { p.add(k) }
                    }
                };
                let (a, b, c2) = (f(0), f(1), f(2));
                let lp: *mut f64 = if null_at == 3 { null_mut() } else { &mut last };
                let pending = unsafe { tick_pending::<M>(self.c) };
                let st = self.checked(
                    cfg,
                    r,
                    "fmi3DoStep",
                    Some(Call::DoStep),
                    Then::Same,
                    |c| unsafe { ffi::do_step::<M>(c, tc, h, 1, a, b, c2, lp) },
                )?;
                if st == 0 && pending {
                    return Err(
                        "fmi3DoStep returned fmi3OK although the last step's eventHandlingNeeded was not handled in \
                         Event Mode (4_2_co-simulation_api.adoc:105)"
                            .into(),
                    );
                }
                if st == 0 && flags[0] != 0 {
                    if !self.emu {
                        return Err(
                            "fmi3DoStep returned eventHandlingNeeded with eventModeUsed = false (4_2:106)".into(),
                        );
                    }
                    self.t = tc + h;
                    r.output_ticks += 1;
                    if rng.chance(0.8) {
                        self.handle_tick(cfg, r)?;
                    }
                    return Ok(());
                }
                if st == 0 {
                    if self.me {
                        return Err(
                            "fmi3DoStep returned fmi3OK on a Model Exchange instance".into()
                        );
                    }
                    if !last.is_finite() {
                        return Err(format!("fmi3DoStep returned lastSuccessfulTime {last}"));
                    }
                    self.t = tc + h;
                    if rng.chance(0.15) {
                        self.honest_state(rng, cfg, r)?;
                    }
                }
            }
            12 | 13 => {
                let inputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Input);
                let n = rng.pick(&[0usize, 1, 1, 2, 4]);
                let vrs: Vec<Vr> = (0..n)
                    .map(|_| {
                        if !inputs.is_empty() && rng.chance(0.7) {
                            rng.pick(&inputs)
                        } else {
                            any_vr(rng)
                        }
                    })
                    .collect();
                let nv = count(rng, n);
                let vals: Vec<f64> = (0..n.max(nv))
                    .map(|_| {
                        if rng.chance(0.6) {
                            1e-5 * (1.0 + rng.below(100) as f64)
                        } else {
                            rng.pick(&WILD)
                        }
                    })
                    .collect();
                let vp = if nv > 0 && rng.chance(0.03) {
                    null()
                } else {
                    vals.as_ptr()
                };
                let rp = if n > 0 && rng.chance(0.03) {
                    null()
                } else {
                    vrs.as_ptr()
                };
                self.checked(
                    cfg,
                    r,
                    "fmi3SetFloat64",
                    Some(Call::Set),
                    Then::Same,
                    |c| unsafe { ffi::set_float64::<M>(c, rp, n, vp, nv) },
                )?;
            }
            14 => {
                let n = rng.pick(&[0usize, 1, 2]);
                let vrs: Vec<Vr> = (0..n).map(|_| any_vr(rng)).collect();
                let nv = count(rng, n);
                let vals: Vec<i32> = (0..n.max(nv))
                    .map(|_| rng.pick(&[0, 1, 2, 3, -1, i32::MAX, i32::MIN, 7]))
                    .collect();
                self.checked(
                    cfg,
                    r,
                    "fmi3SetInt32",
                    Some(Call::Set),
                    Then::Same,
                    |c| unsafe { ffi::set_int32::<M>(c, vrs.as_ptr(), n, vals.as_ptr(), nv) },
                )?;
            }
            15 => {
                let vrs = [any_vr(rng)];
                let vals: [Fmi3Boolean; 1] = [rng.pick(&[0, 1, 2, 255])];
                self.checked(
                    cfg,
                    r,
                    "fmi3SetBoolean",
                    Some(Call::Set),
                    Then::Same,
                    |c| unsafe { ffi::set_boolean::<M>(c, vrs.as_ptr(), 1, vals.as_ptr(), 1) },
                )?;
            }
            16..=18 => {
                let n = rng.pick(&[1usize, 3, 8]);
                let vrs: Vec<Vr> = (0..n).map(|_| any_vr(rng)).collect();
                let nv = count(rng, n);
                let mut out = vec![0.0; n.max(nv)];
                let op = if rng.chance(0.03) {
                    null_mut()
                } else {
                    out.as_mut_ptr()
                };
                let st = self.checked(
                    cfg,
                    r,
                    "fmi3GetFloat64",
                    Some(Call::Get),
                    Then::Same,
                    |c| unsafe { ffi::get_float64::<M>(c, vrs.as_ptr(), n, op, nv) },
                )?;
                if st == 0 && !out[..nv].iter().all(|x| x.is_finite()) {
                    return Err(format!(
                        "fmi3GetFloat64({vrs:?}) returned fmi3OK with {out:?}"
                    ));
                }
                let mut i = [0i32; 8];
                let mut b = [0 as Fmi3Boolean; 8];
                self.checked(
                    cfg,
                    r,
                    "fmi3GetInt32",
                    Some(Call::Get),
                    Then::Same,
                    |c| unsafe { ffi::get_int32::<M>(c, vrs.as_ptr(), n, i.as_mut_ptr(), n) },
                )?;
                self.checked(
                    cfg,
                    r,
                    "fmi3GetBoolean",
                    Some(Call::Get),
                    Then::Same,
                    |c| unsafe { ffi::get_boolean::<M>(c, vrs.as_ptr(), 1, b.as_mut_ptr(), 1) },
                )?;
            }
            19 => {
                let outputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Output);
                let vrs = [if !outputs.is_empty() && rng.chance(0.7) {
                    rng.pick(&outputs)
                } else {
                    any_vr(rng)
                }];
                let orders = [rng.pick(&[1, 1, 2, 3, 0, -1])];
                let mut out = [0.0f64; 2];
                let nv = rng.pick(&[1usize, 1, 0, 2]);
                let st = self.checked(
                    cfg,
                    r,
                    "fmi3GetOutputDerivatives",
                    Some(Call::GetOutputDerivatives),
                    Then::Same,
                    |c| unsafe {
                        ffi::get_output_derivatives::<M>(
                            c,
                            vrs.as_ptr(),
                            1,
                            orders.as_ptr(),
                            out.as_mut_ptr(),
                            nv,
                        )
                    },
                )?;
                if st == 0 && !out[..nv].iter().all(|x| x.is_finite()) {
                    return Err(format!(
                        "fmi3GetOutputDerivatives returned fmi3OK with {out:?}"
                    ));
                }
            }
            20 => {
                let mut st: *mut c_void = null_mut();
                if self.checked(
                    cfg,
                    r,
                    "fmi3GetFMUState",
                    Some(Call::FmuState),
                    Then::Same,
                    |c| unsafe { ffi::get_fmu_state::<M>(c, &mut st) },
                )? == 0
                {
                    self.states.push((st, state));
                }
            }
            21 => {
                if let Some(&(st, saved)) = self.states.get(rng.below(self.states.len().max(1))) {
                    if self.checked(
                        cfg,
                        r,
                        "fmi3SetFMUState",
                        Some(Call::FmuState),
                        Then::To(saved),
                        |c| unsafe { ffi::set_fmu_state::<M>(c, st) },
                    )? == 0
                    {
                        self.t = unsafe { time_of::<M>(self.c) };
                    }
                } else {
                    // No state yet: a NULL and a foreign pointer are refused.
                    let mut x = 0u64;
                    let p = if rng.chance(0.5) {
                        null_mut()
                    } else {
                        &mut x as *mut u64 as *mut c_void
                    };
                    self.checked(
                        cfg,
                        r,
                        "fmi3SetFMUState",
                        Some(Call::FmuState),
                        Then::Same,
                        |c| unsafe { ffi::set_fmu_state::<M>(c, p) },
                    )?;
                }
            }
            22 => self.tampered_state(rng, cfg, r)?,
            23 => {
                if rng.chance(0.5) {
                    self.reset(cfg, r)?;
                } else {
                    self.checked(
                        cfg,
                        r,
                        "fmi3Terminate",
                        Some(Call::Terminate),
                        Then::To(State::Terminated),
                        |c| unsafe { ffi::terminate::<M>(c) },
                    )?;
                }
            }
            24 => {
                let names = [
                    c"logEvents".as_ptr(),
                    c"logAll".as_ptr(),
                    c"logStatusError".as_ptr(),
                    c"nonsense".as_ptr(),
                    c"logStatusWarning".as_ptr(),
                ];
                let k = rng.below(names.len());
                let n = rng.below(2);
                let on = rng.chance(0.5);
                let st = self.checked(
                    cfg,
                    r,
                    "fmi3SetDebugLogging",
                    Some(Call::SetDebugLogging),
                    Then::Same,
                    |c| unsafe { ffi::set_debug_logging::<M>(c, on as u8, n, names[k..].as_ptr()) },
                )?;
                if st == 0 {
                    if n == 0 {
                        (self.log_errors, self.log_all) = (on, on);
                    } else if k == 1 {
                        self.log_all = on;
                    } else if k == 2 {
                        self.log_errors = on;
                    }
                }
            }
            _ => self.unoffered(rng, cfg, r)?,
        }
        Ok(())
    }

    /// The functions this FMU does not offer (every one fmi3Error), those of no variable type
    /// it has, the clock intervals, and calls on a NULL or foreign instance pointer.
    fn unoffered(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let vrs = [rng.below(M::INFO.variables.len() + M::CLOCKS.len()) as Vr];
        match rng.below(6) {
            0 => {
                let (call, name) = rng.pick(&[
                    (
                        Call::GetDirectionalOrAdjointDerivative,
                        "fmi3GetDirectionalDerivative",
                    ),
                    (Call::EnterConfigurationMode, "fmi3EnterConfigurationMode"),
                    (Call::ExitConfigurationMode, "fmi3ExitConfigurationMode"),
                    (Call::GetVariableDependencies, "fmi3GetVariableDependencies"),
                    (Call::EvaluateDiscreteStates, "fmi3EvaluateDiscreteStates"),
                ]);
                self.checked(cfg, r, name, None, Then::Same, |c| {
                    ffi::refuse::<M>(c, call, name, "not offered (fuzz)")
                })?;
            }
            1 => {
                // The other interface's functions (the table has them as not of this one) and
                // Scheduled Execution's, which no instance offers.
                let mut x = [0.0f64; 4];
                let mut b = [0 as Fmi3Boolean; 4];
                let xp = x.as_mut_ptr();
                let bp = b.as_mut_ptr();
                let mut n = 0usize;
                match (self.me, rng.below(6)) {
                    (_, 0) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3ActivateModelPartition",
                            None,
                            Then::Same,
                            |c| {
                                ffi::refuse::<M>(
                                    c,
                                    Call::ActivateModelPartition,
                                    "fmi3ActivateModelPartition",
                                    "a function of Scheduled Execution",
                                )
                            },
                        )?;
                    }
                    (false, 1) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3SetTime",
                            Some(Call::SetTime),
                            Then::Same,
                            |c| unsafe { ffi::set_time::<M>(c, 0.0) },
                        )?;
                    }
                    (false, 2) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3GetContinuousStates",
                            Some(Call::GetContinuousStates),
                            Then::Same,
                            |c| unsafe { ffi::get_continuous_states::<M>(c, xp, 1) },
                        )?;
                    }
                    (false, 3) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3EnterContinuousTimeMode",
                            Some(Call::EnterContinuousTimeMode),
                            Then::Same,
                            |c| unsafe { ffi::enter_continuous_time_mode::<M>(c) },
                        )?;
                    }
                    (false, 4) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3CompletedIntegratorStep",
                            Some(Call::CompletedIntegratorStep),
                            Then::Same,
                            |c| unsafe { ffi::completed_integrator_step::<M>(c, 1, bp, bp.add(1)) },
                        )?;
                    }
                    (false, _) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3GetNumberOfEventIndicators",
                            Some(Call::GetNumberOfEventIndicators),
                            Then::Same,
                            |c| unsafe {
                                ffi::get_number_of::<M>(c, Call::GetNumberOfEventIndicators, &mut n)
                            },
                        )?;
                    }
                    (true, 1 | 2) => {
                        self.checked(
                            cfg,
                            r,
                            "fmi3EnterStepMode",
                            Some(Call::EnterStepMode),
                            Then::Same,
                            |c| unsafe { ffi::enter_step_mode::<M>(c) },
                        )?;
                    }
                    (true, 3 | 4) => {
                        let st = self.t;
                        self.checked(
                            cfg,
                            r,
                            "fmi3DoStep",
                            Some(Call::DoStep),
                            Then::Same,
                            |c| unsafe {
                                ffi::do_step::<M>(c, st, 1e-5, 1, bp, bp.add(1), bp.add(2), xp)
                            },
                        )?;
                    }
                    (true, _) => {
                        let outputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Output);
                        let vrs = [outputs.first().copied().unwrap_or(0)];
                        self.checked(
                            cfg,
                            r,
                            "fmi3GetOutputDerivatives",
                            Some(Call::GetOutputDerivatives),
                            Then::Same,
                            |c| unsafe {
                                ffi::get_output_derivatives::<M>(c, vrs.as_ptr(), 1, &1, xp, 1)
                            },
                        )?;
                    }
                }
            }
            2 => {
                let (name, ty, call) = rng.pick(&[
                    ("fmi3GetFloat32", "Float32", Call::Get),
                    ("fmi3SetInt8", "Int8", Call::Set),
                    ("fmi3GetUInt64", "UInt64", Call::Get),
                    ("fmi3SetBinary", "Binary", Call::Set),
                ]);
                self.checked(cfg, r, name, Some(call), Then::Same, |c| unsafe {
                    ffi::wrong_type::<M>(c, name, ty, vrs.as_ptr(), 1)
                })?;
            }
            3 => {
                let (call, name) = rng.pick(&[
                    (Call::GetInterval, "fmi3GetIntervalDecimal"),
                    (Call::GetShift, "fmi3GetShiftDecimal"),
                    (Call::SetIntervalOrShift, "fmi3SetIntervalDecimal"),
                ]);
                let n = rng.below(2);
                self.checked(cfg, r, name, Some(call), Then::Same, |c| unsafe {
                    ffi::clock_timing::<M>(c, call, name, vrs.as_ptr(), n)
                })?;
            }
            _ => {
                // A NULL or foreign instance pointer: fmi3Error, nothing read, this instance untouched.
                let mut junk = [0u64; 4];
                let p = if rng.chance(0.5) {
                    null_mut()
                } else {
                    junk.as_mut_ptr() as Fmi3Instance
                };
                let st = unsafe {
                    ffi::do_step::<M>(
                        p,
                        0.0,
                        1e-5,
                        1,
                        null_mut(),
                        null_mut(),
                        null_mut(),
                        null_mut(),
                    )
                };
                let st2 = unsafe { ffi::enter_step_mode::<M>(p) };
                if st != ERROR || st2 != ERROR {
                    return Err(format!(
                        "calls on instance pointer {p:p} returned {st}, {st2}"
                    ));
                }
                unsafe { ffi::free_instance::<M>(p) };
            }
        }
        Ok(())
    }

    /// One call of the importer's integrator on a Model Exchange instance: the time, the
    /// states, their derivatives, the event indicators, the nominals, the counts and
    /// fmi3CompletedIntegratorStep, with wild values, wrong lengths and NULL arrays now and
    /// then. Every Float64 passed out with fmi3OK must be finite.
    fn me_call(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let nx = fmi2_slave::me::nx::<M>();
        let ni = fmi2_slave::me::ni::<M>();
        let len = |rng: &mut Rng, n: usize| {
            if rng.chance(0.9) {
                n
            } else {
                rng.pick(&[0, n + 1, n.saturating_sub(1), 5])
            }
        };
        let finite = |what: &str, v: &[f64]| match v.iter().all(|x| x.is_finite()) {
            true => Ok(()),
            false => Err(format!("{what} returned fmi3OK with {v:?}")),
        };
        match rng.below(8) {
            0 | 1 => {
                let h = if rng.chance(0.8) {
                    1e-6
                } else {
                    rng.pick(&STEPS)
                };
                let t = if rng.chance(0.9) {
                    self.t + h
                } else {
                    rng.pick(&[self.t - 1.0, f64::NAN, f64::INFINITY, self.t])
                };
                if self.checked(
                    cfg,
                    r,
                    "fmi3SetTime",
                    Some(Call::SetTime),
                    Then::Same,
                    |c| unsafe { ffi::set_time::<M>(c, t) },
                )? == 0
                {
                    self.t = t;
                }
            }
            2 => {
                // The states moved along their derivatives (or wild), as an integrator sets them.
                let mut x = vec![0.0; nx];
                let mut dx = vec![0.0; nx];
                let ok = unsafe {
                    ffi::get_continuous_states::<M>(self.c, x.as_mut_ptr(), nx) == 0
                        && ffi::get_continuous_state_derivatives::<M>(self.c, dx.as_mut_ptr(), nx)
                            == 0
                };
                // Those two were legal or refused: the state they left is checked below.
                let h = rng.pick(&[1e-6, 1e-6, 1e-4, -1e-6]);
                let mut vals: Vec<f64> = x.iter().zip(&dx).map(|(a, b)| a + h * b).collect();
                let wild = !ok || rng.chance(0.1);
                if wild {
                    for v in vals.iter_mut() {
                        if rng.chance(0.5) {
                            *v = rng.pick(&WILD);
                        }
                    }
                }
                let n = len(rng, nx);
                vals.resize(n.max(nx), 0.0);
                let vp = if n > 0 && rng.chance(0.03) {
                    null()
                } else {
                    vals.as_ptr()
                };
                let st = self.checked(
                    cfg,
                    r,
                    "fmi3SetContinuousStates",
                    Some(Call::SetContinuousStates),
                    Then::Same,
                    |c| unsafe { ffi::set_continuous_states::<M>(c, vp, n) },
                )?;
                // An honest state where the model is in its domain (its derivatives were
                // finite), as the FMI 2.0 harness takes them: after an integrator's step.
                let mut b = [0 as Fmi3Boolean; 2];
                let p = b.as_mut_ptr();
                if !wild
                    && n == nx
                    && st == 0
                    && h > 0.0
                    && rng.chance(0.3)
                    && self.checked(
                        cfg,
                        r,
                        "fmi3CompletedIntegratorStep",
                        Some(Call::CompletedIntegratorStep),
                        Then::Same,
                        |c| unsafe { ffi::completed_integrator_step::<M>(c, 1, p, p.add(1)) },
                    )? == 0
                {
                    self.honest_state(rng, cfg, r)?;
                }
            }
            3 | 4 => {
                let (name, call, n) = rng.pick(&[
                    ("fmi3GetContinuousStates", Call::GetContinuousStates, nx),
                    (
                        "fmi3GetContinuousStateDerivatives",
                        Call::GetContinuousStateDerivatives,
                        nx,
                    ),
                    ("fmi3GetEventIndicators", Call::GetEventIndicators, ni),
                    (
                        "fmi3GetNominalsOfContinuousStates",
                        Call::GetNominalsOfContinuousStates,
                        nx,
                    ),
                ]);
                let n = len(rng, n);
                let mut out = vec![0.0; n];
                let op = if n > 0 && rng.chance(0.03) {
                    null_mut()
                } else {
                    out.as_mut_ptr()
                };
                let st = self.checked(cfg, r, name, Some(call), Then::Same, |c| unsafe {
                    match call {
                        Call::GetContinuousStates => ffi::get_continuous_states::<M>(c, op, n),
                        Call::GetContinuousStateDerivatives => {
                            ffi::get_continuous_state_derivatives::<M>(c, op, n)
                        }
                        Call::GetEventIndicators => ffi::get_event_indicators::<M>(c, op, n),
                        _ => ffi::get_nominals_of_continuous_states::<M>(c, op, n),
                    }
                })?;
                if st == 0 {
                    finite(name, &out)?;
                    if call == Call::GetNominalsOfContinuousStates && out.iter().any(|&v| v <= 0.0)
                    {
                        return Err(format!("{name} returned fmi3OK with {out:?}"));
                    }
                }
            }
            5 => {
                let (name, call) = rng.pick(&[
                    (
                        "fmi3GetNumberOfContinuousStates",
                        Call::GetNumberOfContinuousStates,
                    ),
                    (
                        "fmi3GetNumberOfEventIndicators",
                        Call::GetNumberOfEventIndicators,
                    ),
                ]);
                let mut n = usize::MAX;
                let np: *mut usize = if rng.chance(0.05) { null_mut() } else { &mut n };
                let st = self.checked(cfg, r, name, Some(call), Then::Same, |c| unsafe {
                    ffi::get_number_of::<M>(c, call, np)
                })?;
                let expected = match call {
                    Call::GetNumberOfContinuousStates => nx,
                    _ => ni,
                };
                if st == 0 && n != expected {
                    return Err(format!("{name} returned {n}, the FMU has {expected}"));
                }
            }
            _ => {
                let mut b = [0 as Fmi3Boolean; 2];
                let p = b.as_mut_ptr();
                let null_at = if rng.chance(0.03) { rng.below(2) } else { 9 };
                let (a, e) = (
                    if null_at == 0 { null_mut() } else { p },
                    if null_at == 1 {
                        null_mut()
                    } else {
                        unsafe { p.add(1) }
                    },
                );
                self.checked(
                    cfg,
                    r,
                    "fmi3CompletedIntegratorStep",
                    Some(Call::CompletedIntegratorStep),
                    Then::Same,
                    |c| unsafe { ffi::completed_integrator_step::<M>(c, 1, a, e) },
                )?;
            }
        }
        Ok(())
    }

    fn serialized(&mut self, cfg: &Config, r: &mut Report) -> Result<Option<Vec<u8>>, String> {
        let mut st: *mut c_void = null_mut();
        if self.checked(
            cfg,
            r,
            "fmi3GetFMUState",
            Some(Call::FmuState),
            Then::Same,
            |c| unsafe { ffi::get_fmu_state::<M>(c, &mut st) },
        )? != 0
        {
            return Ok(None);
        }
        let mut size = 0usize;
        let ok = self.checked(
            cfg,
            r,
            "fmi3SerializedFMUStateSize",
            Some(Call::FmuState),
            Then::Same,
            |c| unsafe { ffi::serialized_fmu_state_size::<M>(c, st, &mut size) },
        )? == 0;
        let mut bytes = vec![0u8; if ok { size } else { 0 }];
        let ok = ok
            && self.checked(
                cfg,
                r,
                "fmi3SerializeFMUState",
                Some(Call::FmuState),
                Then::Same,
                |c| unsafe { ffi::serialize_fmu_state::<M>(c, st, bytes.as_mut_ptr(), size) },
            )? == 0;
        unsafe { ffi::free_fmu_state::<M>(self.c, &mut st) };
        Ok(ok.then_some(bytes))
    }

    /// An fmi3DoStep returned eventHandlingNeeded: Event Mode, where an output clock must be
    /// active (fmi3GetClock) until fmi3UpdateDiscreteStates deactivates it (`2_3:575`), then
    /// Step Mode.
    fn handle_tick(&mut self, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let outs: Vec<Vr> = M::CLOCKS
            .iter()
            .filter(|c| c.causality == Causality::Output)
            .map(|c| c.vr)
            .collect();
        if self.checked(
            cfg,
            r,
            "fmi3EnterEventMode",
            Some(Call::EnterEventMode),
            Then::To(State::EventMode),
            |c| unsafe { ffi::enter_event_mode::<M>(c) },
        )? != 0
        {
            return Err("fmi3EnterEventMode after eventHandlingNeeded was refused".into());
        }
        let mut active = vec![0 as Fmi3Boolean; outs.len()];
        for (when, want) in [("before", true), ("after", false)] {
            if !want {
                self.update(cfg, r, false)?;
            }
            let p = active.as_mut_ptr();
            let st = self.checked(
                cfg,
                r,
                "fmi3GetClock",
                Some(Call::GetClock),
                Then::Same,
                |c| unsafe { ffi::get_clock::<M>(c, outs.as_ptr(), outs.len(), p) },
            )?;
            if st != 0 {
                return Err(format!(
                    "fmi3GetClock of the output clocks {when} fmi3UpdateDiscreteStates failed"
                ));
            }
            if active.iter().any(|&a| a != 0) != want {
                return Err(format!(
                    "after eventHandlingNeeded the output clocks are {active:?} {when} fmi3UpdateDiscreteStates"
                ));
            }
        }
        if self.checked(
            cfg,
            r,
            "fmi3EnterStepMode",
            Some(Call::EnterStepMode),
            Then::To(State::StepMode),
            |c| unsafe { ffi::enter_step_mode::<M>(c) },
        )? != 0
        {
            return Err("fmi3EnterStepMode after the handled tick was refused".into());
        }
        r.ticks_handled += 1;
        Ok(())
    }

    /// A state saved right after a successful fmi3DoStep: a fresh instance must accept it and
    /// continue bit for bit like this one.
    fn honest_state(&mut self, rng: &mut Rng, cfg: &Config, r: &mut Report) -> Result<(), String> {
        let Some(bytes) = self.serialized(cfg, r)? else {
            return Ok(());
        };
        r.honest_states += 1;
        let rec = Recorder::default();
        let token = CString::new(crate::instantiation_token::<M>()).expect("token");
        let twin = unsafe {
            match self.me {
                true => instantiate_me::<M>(&rec, token.as_ptr(), true),
                false => instantiate::<M>(&rec, token.as_ptr(), true, self.emu),
            }
        };
        if twin.is_null() {
            return Err("the instantiation of the twin failed".into());
        }
        let result = (|| {
            let mut st: *mut c_void = null_mut();
            let status = unsafe {
                ffi::deserialize_fmu_state::<M>(twin, bytes.as_ptr(), bytes.len(), &mut st)
            };
            if status != 0 {
                let why = rec
                    .messages
                    .lock()
                    .ok()
                    .and_then(|m| m.last().map(|x| x.1.clone()));
                return Err(format!(
                    "an honest state was refused: {}",
                    why.unwrap_or_default()
                ));
            }
            let set = unsafe { ffi::set_fmu_state::<M>(twin, st) };
            unsafe { ffi::free_fmu_state::<M>(twin, &mut st) };
            if set != 0 {
                return Err("fmi3SetFMUState of an honest state failed".into());
            }
            let inputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Input);
            let outputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Output);
            // The inputs the instance has, moved a little from round to round (the model's own
            // range: random ones would make some models, the controller, discard the step).
            let mut now = vec![0.0; inputs.len()];
            if unsafe {
                ffi::get_float64::<M>(
                    self.c,
                    inputs.as_ptr(),
                    inputs.len(),
                    now.as_mut_ptr(),
                    now.len(),
                )
            } != 0
            {
                return Ok(false);
            }
            if self.me {
                return self.me_continue(twin, &inputs, &now);
            }
            for round in 0..3 {
                let vals: Vec<f64> = now
                    .iter()
                    .map(|x| x * (1.0 + 1e-3 * round as f64 * (rng.below(3) as f64 - 1.0)))
                    .collect();
                let mut outs = [vec![0.0; outputs.len()], vec![0.0; outputs.len()]];
                for (k, c) in [self.c, twin].into_iter().enumerate() {
                    let mut flags = [0 as Fmi3Boolean; 3];
                    let mut last = 0.0;
                    let p = flags.as_mut_ptr();
                    let statuses = unsafe {
                        [
                            ffi::set_float64::<M>(
                                c,
                                inputs.as_ptr(),
                                inputs.len(),
                                vals.as_ptr(),
                                vals.len(),
                            ),
                            ffi::do_step::<M>(c, self.t, 1e-5, 1, p, p.add(1), p.add(2), &mut last),
                            ffi::get_float64::<M>(
                                c,
                                outputs.as_ptr(),
                                outputs.len(),
                                outs[k].as_mut_ptr(),
                                outputs.len(),
                            ),
                        ]
                    };
                    if k == 0 && statuses != [0; 3] {
                        // The original itself cannot go on (the plant discards): nothing to compare.
                        return Ok(false);
                    }
                    if k == 1 && statuses != [0; 3] {
                        return Err(format!("the restored honest state answers {statuses:?} where the original answers fmi3OK"));
                    }
                    if flags[0] != 0 {
                        // An output clock ticked: the event handled on both (each must).
                        let mut f5 = [0 as Fmi3Boolean; 5];
                        let mut next = 0.0;
                        let q = f5.as_mut_ptr();
                        let handled = unsafe {
                            [
                                ffi::enter_event_mode::<M>(c),
                                ffi::update_discrete_states::<M>(
                                    c,
                                    q,
                                    q.add(1),
                                    q.add(2),
                                    q.add(3),
                                    q.add(4),
                                    &mut next,
                                ),
                                ffi::enter_step_mode::<M>(c),
                            ]
                        };
                        if handled != [0; 3] {
                            return Err(format!(
                                "the {} could not handle the event of eventHandlingNeeded: {handled:?}",
                                if k == 0 { "original" } else { "restored honest state" }
                            ));
                        }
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
            Ok(true)
        })();
        unsafe { ffi::free_instance::<M>(twin) };
        let continued = result? as usize;
        r.honest_continued += continued;
        if self.me {
            r.me_honest_continued += continued;
        }
        Ok(())
    }

    /// Model Exchange: the instance and its twin (restored from the instance's state) through
    /// three steps of an explicit Euler integrator (the inputs as they are, the time, the
    /// states moved along their derivatives, fmi3CompletedIntegratorStep): the states,
    /// derivatives and Float64 outputs bit for bit. `Ok(false)`: the instance itself cannot go
    /// on (outside its domain), nothing to compare.
    fn me_continue(
        &mut self,
        twin: Fmi3Instance,
        inputs: &[Vr],
        now: &[f64],
    ) -> Result<bool, String> {
        let nx = fmi2_slave::me::nx::<M>();
        let outputs = vrs_of::<M>(VarType::Real, |c| c == Causality::Output);
        let h = 1e-6;
        for _ in 0..3 {
            let t1 = unsafe { time_of::<M>(self.c) } + h;
            let mut seen: [Vec<u64>; 2] = [vec![], vec![]];
            for (k, c) in [self.c, twin].into_iter().enumerate() {
                let (mut x, mut dx, mut y) =
                    (vec![0.0; nx], vec![0.0; nx], vec![0.0; outputs.len()]);
                let mut b = [0 as Fmi3Boolean; 2];
                let p = b.as_mut_ptr();
                let statuses = unsafe {
                    let s0 = ffi::set_float64::<M>(
                        c,
                        inputs.as_ptr(),
                        inputs.len(),
                        now.as_ptr(),
                        now.len(),
                    );
                    let s1 = ffi::get_continuous_states::<M>(c, x.as_mut_ptr(), nx);
                    let s2 = ffi::get_continuous_state_derivatives::<M>(c, dx.as_mut_ptr(), nx);
                    let x1: Vec<f64> = x.iter().zip(&dx).map(|(a, b)| a + h * b).collect();
                    let s3 = ffi::set_time::<M>(c, t1);
                    let s4 = ffi::set_continuous_states::<M>(c, x1.as_ptr(), nx);
                    let s5 = ffi::completed_integrator_step::<M>(c, 1, p, p.add(1));
                    let s6 = ffi::get_float64::<M>(
                        c,
                        outputs.as_ptr(),
                        outputs.len(),
                        y.as_mut_ptr(),
                        y.len(),
                    );
                    [s0, s1, s2, s3, s4, s5, s6]
                };
                if k == 0 && statuses != [0; 7] {
                    return Ok(false);
                }
                if k == 1 && statuses != [0; 7] {
                    return Err(format!(
                        "the restored honest Model Exchange state answers {statuses:?} where the original answers fmi3OK"
                    ));
                }
                seen[k] = x.iter().chain(&dx).chain(&y).map(|v| v.to_bits()).collect();
            }
            if seen[0] != seen[1] {
                return Err("a restored honest Model Exchange state continues differently".into());
            }
            self.t = t1;
        }
        Ok(true)
    }

    /// A serialized state with one thing changed: refused (those with what no honest state
    /// has must be), or accepted, restored and run on.
    fn tampered_state(
        &mut self,
        rng: &mut Rng,
        cfg: &Config,
        r: &mut Report,
    ) -> Result<(), String> {
        let Some(mut bytes) = self.serialized(cfg, r)? else {
            return Ok(());
        };
        let must_refuse = if rng.chance(0.25) {
            Some(tamper_structure_within::<M>(
                rng,
                &mut bytes,
                crate::fmu_state::max_state_bytes::<M>(),
            ))
        } else {
            tamper(rng, &mut bytes);
            None
        };
        r.tampered_states += 1;
        let mut st: *mut c_void = null_mut();
        let status = self.checked(
            cfg,
            r,
            "fmi3DeserializeFMUState",
            Some(Call::FmuState),
            Then::Same,
            |c| unsafe { ffi::deserialize_fmu_state::<M>(c, bytes.as_ptr(), bytes.len(), &mut st) },
        )?;
        if status != 0 {
            r.tampered_refused += 1;
            return Ok(());
        }
        if let Some(what) = must_refuse {
            unsafe { ffi::free_fmu_state::<M>(self.c, &mut st) };
            return Err(format!(
                "fmi3DeserializeFMUState accepted a state with {what} ({} bytes)",
                bytes.len()
            ));
        }
        r.tampered_accepted += 1;
        // The state it restores is the one its bytes name (checked by the layer to be consistent).
        let named = serde_json::from_slice::<serde_json::Value>(&bytes)
            .ok()
            .and_then(|v| v.pointer("/snapshot/state").cloned())
            .and_then(|s| serde_json::from_value::<State>(s).ok());
        let then = named.map_or(Then::Any, Then::To);
        if self.checked(
            cfg,
            r,
            "fmi3SetFMUState",
            Some(Call::FmuState),
            then,
            |c| unsafe { ffi::set_fmu_state::<M>(c, st) },
        )? == 0
        {
            self.t = unsafe { time_of::<M>(self.c) };
        }
        unsafe { ffi::free_fmu_state::<M>(self.c, &mut st) };
        Ok(())
    }
}
