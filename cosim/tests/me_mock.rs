//! The Model Exchange loop (`cosim::MeLoop`) against mock FMUs whose events have closed forms:
//! a plant x'' = -w² x whose velocity is reversed and halved when x reaches 0 (a state event
//! that does not end the run) and a controller with a time event every `period` (its cycle
//! end) that can move its next event, ask to terminate or ask for a step event. What the
//! project's FMUs never do, checked against FMI 2.0.5 §3.2.2: the state event located and the
//! run continuing from the solver's accuracy, the trace never set before the committed time,
//! a new nextEventTime after an event followed, a terminating FMU named, one Event Mode for a
//! step event at the cycle end.
use cosim::{Error, Group, MeLoop, MeOptions, MeSlave, Recorder, Result, Slave};
use fmi2_slave::{EventInfo, VarType, Vr};

const NAMES: &[&str] = &[
    "x",
    "v",
    "acc",
    "i",
    "u",
    "cycle",
    "cycle_time",
    "gains_rejected",
    "Q",
    "z1",
    "z2",
    "z3",
    "K1",
    "K2",
    "K3",
    "k",
    "Kp1",
    "Kp2",
    "Kp3",
    "kp",
    "x_ref",
    "v_ref",
    "a_ref",
    "g1",
    "g2",
    "g3",
    "g4",
    "g5",
    "g6",
    "g7",
    "g8",
];

#[derive(Default)]
struct Common {
    name: String,
    reals: std::collections::HashMap<Vr, f64>,
    ints: std::collections::HashMap<Vr, i32>,
    t: f64,
    log: Vec<String>,
}

fn vr_of(name: &str) -> Option<(Vr, VarType)> {
    // The recorder asks for names of the records module; answer any name.
    let k = NAMES
        .iter()
        .position(|n| *n == name)
        .unwrap_or(1000 + name.len()) as Vr;
    let k = if k >= 1000 {
        // hash the name to a vr
        1000 + name
            .bytes()
            .fold(0u32, |a, b| a.wrapping_mul(31).wrapping_add(b as u32))
            % 100000
    } else {
        k
    };
    let ty = match name {
        "cycle" => VarType::Integer,
        "gains_rejected" => VarType::Boolean,
        _ => VarType::Real,
    };
    Some((k, ty))
}

/// Plant: x'' = -w^2 x (states x, v, i), indicator z = x; at the event v := -e v.
struct Plant {
    c: Common,
    s: [f64; 3],
    w: f64,
    e: f64,
    last_cycle: i32,
    start: [f64; 3],
    pub events: Vec<f64>,
    pub max_time_past: f64,
}

/// Controller: one state (integral of x), u = 0, time event every T.
struct Ctrl {
    c: Common,
    q: f64,
    cycle_start: f64,
    period: f64,
    last_cycle: i32,
    /// After the first non-cycle event, announce the next time event at event + shift.
    shift_after_event: Option<f64>,
    announced: Option<f64>,
    terminate_at: Option<f64>,
    step_event_at_end: bool,
    pub max_time_past_announced: f64,
    pub enter_events: Vec<f64>,
    in_ct: bool,
}

macro_rules! slave_common {
    () => {
        fn name(&self) -> &str {
            &self.c.name
        }
        fn variable(&self, name: &str) -> Option<(Vr, VarType)> {
            vr_of(name)
        }
        fn variable_names(&self) -> Vec<&str> {
            NAMES.to_vec()
        }
        fn setup_experiment(&mut self, _s: f64, _e: Option<f64>) -> Result<()> {
            Ok(())
        }
        fn enter_initialization_mode(&mut self) -> Result<()> {
            Ok(())
        }
        fn exit_initialization_mode(&mut self) -> Result<()> {
            Ok(())
        }
        fn set_real(&mut self, g: &Group, v: &[f64]) -> Result<()> {
            for (vr, x) in g.vrs.iter().zip(v) {
                self.c.reals.insert(*vr, *x);
            }
            Ok(())
        }
        fn get_integer(&mut self, g: &Group, out: &mut [i32]) -> Result<()> {
            for (vr, o) in g.vrs.iter().zip(out) {
                *o = *self.c.ints.get(vr).unwrap_or(&0);
            }
            Ok(())
        }
        fn set_integer(&mut self, g: &Group, v: &[i32]) -> Result<()> {
            for (vr, x) in g.vrs.iter().zip(v) {
                self.c.ints.insert(*vr, *x);
            }
            Ok(())
        }
        fn get_boolean(&mut self, _g: &Group, out: &mut [bool]) -> Result<()> {
            out.fill(false);
            Ok(())
        }
        fn set_boolean(&mut self, _g: &Group, _v: &[bool]) -> Result<()> {
            Ok(())
        }
        fn get_real_output_derivatives(
            &mut self,
            _g: &Group,
            _o: &[i32],
            _out: &mut [f64],
        ) -> Result<()> {
            Err(Error::master("no"))
        }
        fn set_real_input_derivatives(&mut self, _g: &Group, _o: &[i32], _v: &[f64]) -> Result<()> {
            Err(Error::master("no"))
        }
        fn do_step(&mut self, _t: f64, _h: f64) -> Result<()> {
            Err(Error::master("no"))
        }
    };
}

impl Slave for Plant {
    slave_common!();
    fn get_real(&mut self, g: &Group, out: &mut [f64]) -> Result<()> {
        for (vr, o) in g.vrs.iter().zip(out.iter_mut()) {
            *o = match *vr {
                0 => self.s[0],
                1 => self.s[1],
                2 => -self.w * self.w * self.s[0],
                3 => self.s[2],
                k => *self.c.reals.get(&k).unwrap_or(&0.0),
            };
        }
        Ok(())
    }
}

impl MeSlave for Plant {
    fn number_of_states(&self) -> usize {
        3
    }
    fn number_of_event_indicators(&self) -> usize {
        1
    }
    fn set_time(&mut self, t: f64) -> Result<()> {
        if t < self.max_time_past {
            self.c.log.push(format!(
                "set_time({t:.17}) before committed {:.17}",
                self.max_time_past
            ));
        }
        self.c.t = t;
        Ok(())
    }
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<()> {
        self.s.copy_from_slice(x);
        Ok(())
    }
    fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()> {
        x.copy_from_slice(&self.s);
        Ok(())
    }
    fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()> {
        dx.copy_from_slice(&[self.s[1], -self.w * self.w * self.s[0], 0.0]);
        Ok(())
    }
    fn get_event_indicators(&mut self, z: &mut [f64]) -> Result<()> {
        z[0] = self.s[0];
        Ok(())
    }
    fn enter_event_mode(&mut self) -> Result<()> {
        self.max_time_past = self.c.t;
        Ok(())
    }
    fn new_discrete_states(&mut self) -> Result<EventInfo> {
        let mut info = EventInfo::default();
        let cycle = *self.c.ints.get(&5).unwrap_or(&0);
        if cycle != self.last_cycle {
            self.last_cycle = cycle;
            self.s = self.start;
            info.values_of_continuous_states_changed = true;
        } else if self.s[0] <= 0.0 && self.s[1] < 0.0 {
            self.events.push(self.c.t);
            self.s[1] *= -self.e;
            info.values_of_continuous_states_changed = true;
        }
        Ok(info)
    }
    fn enter_continuous_time_mode(&mut self) -> Result<()> {
        Ok(())
    }
    fn completed_integrator_step(&mut self, _n: bool) -> Result<(bool, bool)> {
        self.max_time_past = self.c.t;
        Ok((false, false))
    }
    fn recent_messages(&self) -> Vec<String> {
        self.c.log.clone()
    }
}

impl Slave for Ctrl {
    slave_common!();
    fn get_real(&mut self, g: &Group, out: &mut [f64]) -> Result<()> {
        for (vr, o) in g.vrs.iter().zip(out.iter_mut()) {
            *o = match *vr {
                4 => 0.0,
                6 => self.period,
                8 => self.q,
                k => *self.c.reals.get(&k).unwrap_or(&0.0),
            };
        }
        Ok(())
    }
}

impl MeSlave for Ctrl {
    fn number_of_states(&self) -> usize {
        1
    }
    fn number_of_event_indicators(&self) -> usize {
        0
    }
    fn set_time(&mut self, t: f64) -> Result<()> {
        self.c.t = t;
        if self.in_ct {
            if let Some(a) = self.announced {
                self.max_time_past_announced = self.max_time_past_announced.max(t - a);
            }
        }
        Ok(())
    }
    fn set_continuous_states(&mut self, x: &[f64]) -> Result<()> {
        self.q = x[0];
        Ok(())
    }
    fn get_continuous_states(&mut self, x: &mut [f64]) -> Result<()> {
        x[0] = self.q;
        Ok(())
    }
    fn get_derivatives(&mut self, dx: &mut [f64]) -> Result<()> {
        dx[0] = *self.c.reals.get(&0).unwrap_or(&0.0);
        Ok(())
    }
    fn get_event_indicators(&mut self, _z: &mut [f64]) -> Result<()> {
        Ok(())
    }
    fn enter_event_mode(&mut self) -> Result<()> {
        self.in_ct = false;
        self.enter_events.push(self.c.t);
        Ok(())
    }
    fn new_discrete_states(&mut self) -> Result<EventInfo> {
        let mut info = EventInfo::default();
        let cycle = *self.c.ints.get(&5).unwrap_or(&0);
        if cycle != self.last_cycle {
            self.last_cycle = cycle;
            self.cycle_start = self.c.t;
            self.announced = Some(self.cycle_start + self.period);
        } else if self.announced.is_none() {
            self.announced = Some(self.cycle_start + self.period);
        } else if let Some(s) = self.shift_after_event.take() {
            // A non-cycle event: the cycle end moves (FMI 2.0.5 §3.2.2: the old nextEventTime
            // is obsolete after any event).
            self.announced = Some(self.c.t + s);
        }
        info.next_event_time = self.announced;
        Ok(info)
    }
    fn enter_continuous_time_mode(&mut self) -> Result<()> {
        self.in_ct = true;
        Ok(())
    }
    fn completed_integrator_step(&mut self, _n: bool) -> Result<(bool, bool)> {
        let term = self.terminate_at.is_some_and(|t| self.c.t >= t);
        let step = self.step_event_at_end && self.announced == Some(self.c.t);
        Ok((step, term))
    }
    fn recent_messages(&self) -> Vec<String> {
        vec!["controller says: stop".into()]
    }
}

fn setup(w: f64, period: f64) -> (Plant, Ctrl) {
    let p = Plant {
        c: Common {
            name: "plant".into(),
            ..Default::default()
        },
        s: [1.0, 0.0, 0.0],
        w,
        e: 0.5,
        last_cycle: 0,
        start: [1.0, 0.0, 0.0],
        events: vec![],
        max_time_past: 0.0,
    };
    let c = Ctrl {
        c: Common {
            name: "controller".into(),
            ..Default::default()
        },
        q: 0.0,
        cycle_start: 0.0,
        period,
        last_cycle: 0,
        shift_after_event: None,
        announced: None,
        terminate_at: None,
        step_event_at_end: false,
        max_time_past_announced: 0.0,
        enter_events: vec![],
        in_ct: false,
    };
    (p, c)
}

type Mock = MeLoop<Plant, Ctrl>;

fn start(p: Plant, c: Ctrl, record_dt: Option<f64>) -> Mock {
    let none: Vec<(&str, cosim::Value)> = vec![];
    let opts = MeOptions::default();
    let mut lp = MeLoop::initialize(
        p,
        c,
        none.iter().map(|(n, v)| (*n, v)),
        none.iter().map(|(n, v)| (*n, v)),
        opts,
    )
    .unwrap();
    let every = record_dt.is_some() as usize;
    lp.recorder = Some(Recorder::new(&mut lp.controller, every, &[]).unwrap());
    lp.record_dt = record_dt;
    lp
}

/// x = cos(w t) until x = 0 at t* = π/(2w), then v := -v/2: x = sin(w (t - t*))/2. The event
/// is located to 1e-12, the run continues from the solver's state (x at the cycle end to
/// 1e-8 for w = 1000, where the interpolant alone gave 1.6e-6), the trace follows the closed
/// form and is never sampled before the committed time.
#[test]
fn a_state_event_is_located_and_the_run_continues_from_it() {
    for w in [1.0, 100.0, 1000.0] {
        let ts = std::f64::consts::FRAC_PI_2 / w;
        let period = ts * 1.6;
        let (p, c) = setup(w, period);
        let dt = period / 997.0;
        let mut lp = start(p, c, Some(dt));
        lp.run_cycle().unwrap();
        assert_eq!(lp.plant.events.len(), 1, "w {w}: {:?}", lp.plant.events);
        let t_ev = lp.plant.events[0];
        let rec = lp.recorder.as_ref().unwrap();
        let x_end = rec.cycles[0].x_end;
        let exact_end = 0.5 * (w * (period - ts)).sin();
        let mut worst = 0.0f64;
        for r in &rec.trace {
            let exact = if r.t < t_ev {
                (w * r.t).cos()
            } else {
                0.5 * (w * (r.t - ts)).sin()
            };
            worst = worst.max((r.x - exact).abs());
        }
        println!(
            "w {w}: event at {t_ev:.15} (exact {ts:.15}, rel. {:.1e}); x(t_end) error {:.1e}; \
             trace error {worst:.1e} over {} samples; {:?}",
            (t_ev - ts).abs() / ts,
            (x_end - exact_end).abs(),
            rec.trace.len(),
            lp.stats
        );
        assert!(
            (t_ev - ts).abs() <= 1e-12 * ts.max(1.0),
            "w {w}: {t_ev} vs {ts}"
        );
        assert!(
            (x_end - exact_end).abs() < 1e-8,
            "w {w}: {x_end} vs {exact_end}"
        );
        assert_eq!(rec.trace.len(), 996, "w {w}");
        assert!(worst < 1e-6, "w {w}: {worst}");
        assert!(
            lp.plant.c.log.is_empty(),
            "w {w}: {:?}",
            lp.plant.c.log.first()
        );
        // The bounce and, about 1e-13 s later, the indicator's return to z > 0 (also a change
        // of domain; the plant does nothing there).
        assert_eq!(lp.stats.state_events, 2, "w {w}");
        assert_eq!(lp.stats.time_events, 1);
    }
}

/// A controller that moves its next event after a state event (FMI 2.0.5 §3.2.2: "at most until
/// time = nextEventTime") is followed: Event Mode at the new time, never integrated past it.
#[test]
fn a_next_event_time_announced_at_an_event_is_followed() {
    let ts = std::f64::consts::FRAC_PI_2;
    let (p, mut c) = setup(1.0, ts * 1.6);
    c.shift_after_event = Some(0.1);
    let mut lp = start(p, c, None);
    lp.run_cycle().unwrap();
    let enter = &lp.controller.enter_events;
    println!(
        "Event Mode at {enter:?}; past the announced time by {:e} s",
        lp.controller.max_time_past_announced
    );
    // The bounce, then (1e-13 s later) the indicator's return to z > 0, a change of domain
    // the standard also calls an event, then the moved cycle end; none at the old one.
    assert!((enter[0] - ts).abs() < 1e-12, "{enter:?}");
    let last = *enter.last().unwrap();
    assert!((last - (enter[0] + 0.1)).abs() < 1e-12, "{enter:?}");
    assert!(enter.iter().all(|&t| t <= last), "{enter:?}");
    assert!(lp.controller.max_time_past_announced <= 1e-12);
    assert_eq!(lp.cycle, 1);
}

/// A step event at the cycle end is the time event's: one Event Mode there, with the new
/// `cycle`.
#[test]
fn a_step_event_at_the_cycle_end_is_one_event() {
    let (p, mut c) = setup(1.0, 1.0);
    c.step_event_at_end = true;
    let mut lp = start(p, c, None);
    lp.run_cycle().unwrap();
    assert_eq!(lp.controller.enter_events, vec![1.0]);
    assert_eq!(lp.stats.step_events, 0);
    assert_eq!(lp.controller.last_cycle, 1);
}

/// An FMU that asks to end the simulation from fmi2CompletedIntegratorStep is the one named,
/// with what it logged.
#[test]
fn the_fmu_that_asks_to_terminate_is_named() {
    let (p, mut c) = setup(1.0, 1.0);
    c.terminate_at = Some(0.5);
    let mut lp = start(p, c, None);
    let e = lp.run_cycle().unwrap_err().to_string();
    assert!(
        e.starts_with("controller: fmi2CompletedIntegratorStep")
            && e.contains("controller says: stop"),
        "{e}"
    );
}
