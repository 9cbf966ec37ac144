//! The controller's FMI 3.0 input clock `cycle_reset` through the FMI 3.0 instance: the cycle
//! ended in the Event Mode after the step that reaches the cycle's end gives the Int32 `cycle`
//! path's outputs bit for bit, a state saved with the clock event pending continues bit for bit
//! in another instance after its bytes, and a clock off the cycle's end is refused by name.

use std::cell::RefCell;

use fmi3_slave::{instantiation_token, Instance, LogSink, Refused, State, Status};
use fmu_controller::controller::CYCLE_RESET;
use fmu_controller::{vr, Controller};

#[derive(Default)]
struct Sink(RefCell<Vec<String>>);

impl LogSink for Sink {
    fn log(&self, _: Status, _: &str, message: &str) {
        self.0.borrow_mut().push(message.to_string());
    }
}

type C3 = Instance<Controller, Sink>;

const H: f64 = 1e-4;
/// 10 ms cycles: 100 steps of H.
const CYCLE_TIME: f64 = 1e-2;
const STEPS: usize = 100;

fn controller() -> C3 {
    let mut c = C3::new(
        "controller",
        instantiation_token::<Controller>(),
        Sink::default(),
        true,
        true,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"));
    c.set_float64(&[vr::CYCLE_TIME], &[CYCLE_TIME]).unwrap();
    // Coupling 3: plant first, u held (the masters' "held").
    c.set_int32(&[vr::COUPLING], &[3]).unwrap();
    c.enter_initialization_mode(None, 0.0, None).unwrap();
    c.exit_initialization_mode().unwrap();
    c.update_discrete_states().unwrap();
    c.enter_step_mode().unwrap();
    c
}

/// The inputs at step `k`: a slow motion about the start values, so that the cost and the
/// held law see a changing plant.
fn inputs(_: &C3, k: usize) -> [f64; 4] {
    let s = (k as f64 * 0.37).sin();
    [
        1e-5 * (1.0 + 0.1 * s),
        1e-4 * s,
        1e-3 * s,
        0.52 * (1.0 + 0.01 * s),
    ]
}

const MEASURED: [u32; 4] = [vr::X, vr::V, vr::ACC, vr::I];

/// Steps 0 .. `steps` from t = 0 with [`inputs`], t advanced by H each step (as a master
/// does): a whole cycle when `steps` is STEPS, ending at the cycle's end. Returns the time
/// reached.
fn run_steps(c: &mut C3, steps: usize) -> f64 {
    let mut t = 0.0;
    for n in 0..steps {
        let y = inputs(c, n);
        c.set_float64(&MEASURED, &y).unwrap();
        c.do_step(t, H).unwrap();
        t += H;
    }
    t
}

fn all_outputs(c: &C3) -> Vec<u64> {
    let v = c.values();
    (0..fmu_controller::VARIABLES.len() as u32)
        .filter(|&r| fmu_controller::VARIABLES[r as usize].ty == fmi2_slave::VarType::Real)
        .map(|r| v.r(r).to_bits())
        .collect()
}

/// `cycles` cycles: the Int32 `cycle` raised for the step that reaches each end (`clock`
/// false), or the clock in the Event Mode after it. Returns the outputs after every step.
fn run(clock: bool, cycles: usize) -> Vec<Vec<u64>> {
    let mut c = controller();
    let mut rows = vec![];
    let mut t = 0.0;
    for n in 0..cycles * STEPS {
        let y = inputs(&c, n);
        c.set_float64(&MEASURED, &y).unwrap();
        let end = (n + 1) % STEPS == 0;
        if end && !clock {
            c.set_int32(&[vr::CYCLE], &[((n + 1) / STEPS) as i32])
                .unwrap();
        }
        c.do_step(t, H).unwrap();
        t += H;
        if end && clock {
            c.enter_event_mode().unwrap();
            c.set_clock(&[CYCLE_RESET], &[true]).unwrap();
            c.update_discrete_states().unwrap();
            c.enter_step_mode().unwrap();
        }
        rows.push(all_outputs(&c));
    }
    rows
}

#[test]
fn the_clock_ends_a_cycle_as_the_int32_cycle_does_bit_for_bit() {
    let int32 = run(false, 3);
    let clock = run(true, 3);
    assert_eq!(int32.len(), clock.len());
    for (k, (a, b)) in int32.iter().zip(&clock).enumerate() {
        assert!(
            a == b,
            "step {k}: the clock path's outputs differ from the Int32 path's"
        );
    }
    // The comparison can fail: three cycles were learned (iteration), and the gains moved.
    let c = {
        let mut c = controller();
        run_steps(&mut c, STEPS);
        c.enter_event_mode().unwrap();
        c.set_clock(&[CYCLE_RESET], &[true]).unwrap();
        c.update_discrete_states().unwrap();
        c
    };
    assert_eq!(c.values().i(vr::ITERATION), 1);
    // Without the clock or the Int32 `cycle` no cycle ends: the outputs are the same up to
    // the step that reaches the first cycle's end and differ from there on.
    let mut d = controller();
    let mut t = 0.0;
    let mut none = vec![];
    for n in 0..3 * STEPS {
        let y = inputs(&d, n);
        d.set_float64(&MEASURED, &y).unwrap();
        d.do_step(t, H).unwrap();
        t += H;
        none.push(all_outputs(&d));
    }
    assert_eq!(d.values().i(vr::ITERATION), 0);
    assert!(none[..STEPS - 1] == int32[..STEPS - 1]);
    assert!((STEPS - 1..3 * STEPS).all(|k| none[k] != int32[k]));
}

#[test]
fn a_state_with_the_clock_event_pending_continues_bit_for_bit() {
    let mut a = controller();
    let mut t = run_steps(&mut a, STEPS);
    a.enter_event_mode().unwrap();
    a.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    let snap = a.snapshot().unwrap();
    let bytes = a
        .serialize_snapshot("fmi3SerializeFMUState", &snap)
        .unwrap();
    // (The state holds the controller before the boundary step, for the clock.)
    assert!(String::from_utf8_lossy(&bytes).contains("boundary_start"));
    let mut b = controller();
    let snap_b = b
        .deserialize_snapshot(&bytes)
        .unwrap_or_else(|_| panic!("{:?}", b.sink().0.borrow().last()));
    b.restore(&snap_b).unwrap();
    assert_eq!(b.state(), State::EventMode);
    for c in [&mut a, &mut b] {
        c.update_discrete_states().unwrap();
        c.enter_step_mode().unwrap();
    }
    assert_eq!(a.values().i(vr::ITERATION), 1);
    for n in STEPS..STEPS + 20 {
        for c in [&mut a, &mut b] {
            let y = inputs(c, n);
            c.set_float64(&MEASURED, &y).unwrap();
            c.do_step(t, H).unwrap();
        }
        t += H;
        assert!(all_outputs(&a) == all_outputs(&b), "step {n}");
    }
    // A tampered state: boundary_start of another cycle length is refused by name.
    let text = String::from_utf8(bytes).unwrap();
    let tampered = text.replacen("\"h\":0.0001", "\"h\":0.0002", 1);
    assert_ne!(tampered, text);
    assert_refused(&tampered, "its step is not the last step");
    // The controller before the step with other settings (a cost bound of 3, the parameter
    // says 2): refused, naming the field.
    let at = text.find("\"boundary_start\"").unwrap();
    let (head, tail) = text.split_at(at);
    let other = format!(
        "{head}{}",
        tail.replacen("\"cost_bound\":2.0", "\"cost_bound\":3.0", 1)
    );
    assert_ne!(other, text);
    assert_refused(&other, "cost_bound");
}

/// A state's bytes that a fresh controller must refuse, with `why` in the message.
fn assert_refused(bytes: &str, why: &str) {
    let mut c = controller();
    assert_eq!(
        c.deserialize_snapshot(bytes.as_bytes()).err(),
        Some(Refused::Error),
        "{why}"
    );
    let last = c.sink().0.borrow().last().cloned().unwrap_or_default();
    assert!(
        last.contains("boundary_start") && last.contains(why),
        "{why}: {last}"
    );
}

/// After cycle 1 ended by the clock and the coupling's order told, the controller before the
/// step that reaches cycle 2's end holds this state's learner: one with another count of
/// refusals is refused by name.
#[test]
fn a_boundary_start_with_another_learner_is_refused() {
    let mut a = controller();
    let mut t = run_steps(&mut a, STEPS);
    a.enter_event_mode().unwrap();
    a.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    a.update_discrete_states().unwrap();
    a.enter_step_mode().unwrap();
    for n in STEPS..2 * STEPS {
        let y = inputs(&a, n);
        a.set_float64(&MEASURED, &y).unwrap();
        a.do_step(t, H).unwrap();
        t += H;
    }
    let snap = a.snapshot().unwrap();
    let bytes = a
        .serialize_snapshot("fmi3SerializeFMUState", &snap)
        .unwrap();
    let text = String::from_utf8(bytes).unwrap();
    // The honest state is accepted.
    let mut b = controller();
    assert!(b.deserialize_snapshot(text.as_bytes()).is_ok());
    let at = text.find("\"boundary_start\"").unwrap();
    let (head, tail) = text.split_at(at);
    let r = tail.find("\"candidate\":{\"k1\":").unwrap() + "\"candidate\":{\"k1\":".len();
    let end = r + tail[r..].find(',').unwrap();
    let k1: f64 = tail[r..end].parse().unwrap();
    let other = format!("{head}{}{}{}", &tail[..r], k1 * 1.01, &tail[end..]);
    assert_refused(&other, "its learner is not this state's");
    // The step shifted by 1e-12 s: it still reaches the cycle's end, but does not end at the
    // state's time (the clock would refuse it then): refused now, naming both times.
    let h_at = text.find("\"h\":0.0001").unwrap();
    let t_at = text[..h_at].rfind("\"t\":").unwrap() + 4;
    let t: f64 = text[t_at..h_at - 1].parse().unwrap();
    let shifted = format!("{}{}{}", &text[..t_at], t + 1e-12, &text[h_at - 1..]);
    assert_ne!(shifted, text);
    assert_refused(&shifted, "the state's time");
}

#[test]
fn a_clock_off_the_cycles_end_is_refused_by_name() {
    let mut c = controller();
    run_steps(&mut c, STEPS / 2);
    c.enter_event_mode().unwrap();
    c.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    assert_eq!(c.update_discrete_states().err(), Some(Refused::Error));
    let last = c.sink().0.borrow().last().cloned().unwrap_or_default();
    assert!(
        last.contains("cycle_reset")
            && last.contains("not at the end of a step that ends the running cycle"),
        "{last}"
    );
    assert_eq!(c.state(), State::Terminated);
}

#[test]
fn both_paths_at_once_end_one_cycle_and_the_states_stay_within_the_bound() {
    // A master that raises the Int32 `cycle` for the boundary step and the clock after it: the
    // cycle ends once (the clock at the instant the cycle started ends nothing more).
    let mut c = controller();
    let mut t = 0.0;
    for n in 0..STEPS {
        let y = inputs(&c, n);
        c.set_float64(&MEASURED, &y).unwrap();
        if n + 1 == STEPS {
            c.set_int32(&[vr::CYCLE], &[1]).unwrap();
        }
        c.do_step(t, H).unwrap();
        t += H;
    }
    let learned = |c: &C3| {
        let v = c.values();
        let gains = [vr::K1, vr::K2, vr::K3, vr::K, vr::Q, vr::U].map(|r| v.r(r).to_bits());
        (gains, v.i(vr::ITERATION))
    };
    let after_step = learned(&c);
    assert_eq!(after_step.1, 1);
    c.enter_event_mode().unwrap();
    c.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    c.update_discrete_states().unwrap();
    c.enter_step_mode().unwrap();
    // (z follows the inputs as set, as in any Event Mode; the gains, Q and u do not move.)
    assert_eq!(learned(&c), after_step, "the clock ended a second cycle");
    // The serialized states with the controller before the boundary step (in the model and,
    // in Event Mode, in the instant's model too) stay well within the layer's bound.
    let mut a = controller();
    run_steps(&mut a, STEPS);
    let step_mode = a.snapshot().unwrap();
    let step_bytes = a
        .serialize_snapshot("fmi3SerializeFMUState", &step_mode)
        .unwrap()
        .len();
    a.enter_event_mode().unwrap();
    a.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    let event_mode = a.snapshot().unwrap();
    let event_bytes = a
        .serialize_snapshot("fmi3SerializeFMUState", &event_mode)
        .unwrap()
        .len();
    let bound = fmi3_slave::fmu_state::max_state_bytes::<Controller>();
    println!("serialized: Step Mode {step_bytes} B, Event Mode {event_bytes} B, bound {bound} B");
    assert!(2 * event_bytes < bound, "{event_bytes} of {bound}");
}
