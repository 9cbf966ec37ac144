//! The counter's output clock `cycle_tick` through the FMI 3.0 Co-Simulation instance: it ticks
//! at the steps that end a cycle (fmi3DoStep returns eventHandlingNeeded), fmi3GetClock reports
//! it active in the Event Mode that follows and inactive after fmi3UpdateDiscreteStates, the
//! Int32 `cycle` counts as before, a step before the event is handled and a set of the output
//! clock are refused by name, and FMU states carry a pending tick (and refuse an invented one).

use fmi3_slave::{instantiation_token, Instance, Refused, State};
use fmu_counter::{vr, Counter, CYCLE_TICK};

use crate::messages::Sink;

type K3 = Instance<Counter, Sink>;

const H: f64 = 1e-5;

/// A counter with 5 ms cycles (500 steps of H) in Step Mode at t = 0.
fn counter() -> K3 {
    counter_with(5e-3, None)
}

/// A counter with cycles of `cycle_time` [s] and `lead` lead steps (None: the default), in
/// Step Mode at t = 0.
fn counter_with(cycle_time: f64, lead: Option<i32>) -> K3 {
    let mut k = K3::new(
        "counter",
        instantiation_token::<Counter>(),
        Sink::default(),
        true,
        true,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"));
    k.set_float64(&[vr::CYCLE_TIME], &[cycle_time]).unwrap();
    if let Some(lead) = lead {
        k.set_int32(&[vr::LEAD_STEPS], &[lead]).unwrap();
    }
    k.enter_initialization_mode(None, 0.0, None).unwrap();
    k.exit_initialization_mode().unwrap();
    k.update_discrete_states().unwrap();
    k.enter_step_mode().unwrap();
    k
}

fn clock(k: &mut K3) -> bool {
    let mut a = [false];
    k.get_clock(&[CYCLE_TICK], &mut a).unwrap();
    a[0]
}

fn cycle(k: &mut K3) -> i32 {
    let mut c = [0];
    k.get_int32(&[vr::CYCLE], &mut c).unwrap();
    c[0]
}

#[test]
fn the_output_clock_ticks_at_each_cycle_end_until_the_update() {
    let mut k = counter();
    let mut ticks = vec![];
    for n in 1..=1600 {
        let t = k.time();
        let out = k.do_step(t, H).unwrap();
        if out.event_handling_needed {
            ticks.push(n);
            k.enter_event_mode().unwrap();
            assert!(
                clock(&mut k),
                "step {n}: the clock is inactive in Event Mode"
            );
            // The tick changes no variable: cycle changed a step before (lead_steps = 1).
            assert_eq!(cycle(&mut k), n / 500);
            let d = k.update_discrete_states().unwrap();
            assert!(!d.discrete_states_need_update);
            assert!(
                !clock(&mut k),
                "step {n}: the clock is active after the update"
            );
            k.enter_step_mode().unwrap();
        }
    }
    assert_eq!(ticks, [500, 1000, 1500]);
    assert_eq!(cycle(&mut k), 3);
    // Event Mode entered without a tick: the clock is inactive.
    k.enter_event_mode().unwrap();
    assert!(!clock(&mut k));
    k.update_discrete_states().unwrap();
    k.enter_step_mode().unwrap();
    // fmi3GetClock in Step Mode is refused (the clock is read in Event Mode, 2_3:582).
    assert_eq!(
        k.get_clock(&[CYCLE_TICK], &mut [false]),
        Err(Refused::Error)
    );
    assert_eq!(k.state(), State::Terminated);
}

#[test]
fn lead_steps_moves_the_counter_not_the_tick() {
    for lead in [0, 1] {
        let mut k = counter_with(1e-3, Some(lead));
        let mut first_change = None;
        for n in 1..=100 {
            let t = k.time();
            let out = k.do_step(t, H).unwrap();
            if first_change.is_none() && cycle(&mut k) == 1 {
                first_change = Some(n);
            }
            if out.event_handling_needed {
                assert_eq!(n, 100, "lead_steps {lead}");
                k.enter_event_mode().unwrap();
                k.update_discrete_states().unwrap();
                k.enter_step_mode().unwrap();
            }
        }
        assert_eq!(first_change, Some(100 - lead as usize), "lead_steps {lead}");
    }
}

#[test]
fn illegal_calls_around_the_output_clock_are_refused_by_name() {
    // A step before the event is handled.
    let mut k = counter();
    for _ in 0..500 {
        let t = k.time();
        k.do_step(t, H).unwrap();
    }
    let t = k.time();
    assert_eq!(k.do_step(t, H).err(), Some(Refused::Error));
    let m = k.sink().last();
    assert!(
        m.contains("fmi3DoStep") && m.contains("'cycle_tick'") && m.contains("eventHandlingNeeded"),
        "{m}"
    );
    assert_eq!(k.state(), State::Terminated);
    // The importer does not set an output clock.
    let mut k = counter();
    k.enter_event_mode().unwrap();
    assert_eq!(k.set_clock(&[CYCLE_TICK], &[true]), Err(Refused::Error));
    let m = k.sink().last();
    assert!(
        m.contains("fmi3SetClock") && m.contains("'cycle_tick'") && m.contains("only input clocks"),
        "{m}"
    );
    // A clock that does not exist, and a variable as a clock.
    let mut k = counter();
    k.enter_event_mode().unwrap();
    assert_eq!(k.get_clock(&[vr::CYCLE], &mut [false]), Err(Refused::Error));
    let m = k.sink().last();
    assert!(
        m.contains("fmi3GetClock") && m.contains("'cycle'") && m.contains("not a Clock"),
        "{m}"
    );
}

#[test]
fn fmu_states_carry_a_pending_tick_and_refuse_an_invented_one() {
    let mut k = counter();
    for _ in 0..500 {
        let t = k.time();
        k.do_step(t, H).unwrap();
    }
    // Saved in Step Mode with the tick pending: restored elsewhere, the step is refused there
    // too and the Event Mode shows the clock.
    let snap = k.snapshot().unwrap();
    let bytes = k
        .serialize_snapshot("fmi3SerializeFMUState", &snap)
        .unwrap();
    let mut j = counter();
    let s = j.deserialize_snapshot(&bytes).unwrap();
    j.restore(&s).unwrap();
    let mut twin = counter();
    twin.restore(&s).unwrap();
    let t = j.time();
    assert_eq!(j.do_step(t, H).err(), Some(Refused::Error));
    twin.enter_event_mode().unwrap();
    assert!(clock(&mut twin));
    twin.update_discrete_states().unwrap();
    twin.enter_step_mode().unwrap();
    // The same state with the tick erased (the clock inactive, not handled): refused, so that
    // no state skips the Event Mode the tick asks for.
    let text = String::from_utf8(bytes.clone()).unwrap();
    let erased = text.replacen("\"clocks\":[true]", "\"clocks\":[false]", 1);
    assert_ne!(erased, text);
    assert_state_refused(
        &erased,
        "'cycle_tick' (output) was ticked by the last fmi3DoStep and is inactive",
    );
    // After the tick was handled (Step Mode again, before the next step) the state says so;
    // without that it is the erased state above, refused alike.
    let snap = twin.snapshot().unwrap();
    let handled = String::from_utf8(
        twin.serialize_snapshot("fmi3SerializeFMUState", &snap)
            .unwrap(),
    )
    .unwrap();
    assert!(handled.contains("\"clocks\":[false]") && handled.contains("\"ticks_handled\":true"));
    assert!(counter().deserialize_snapshot(handled.as_bytes()).is_ok());
    let unhandled = handled.replacen("\"ticks_handled\":true", "\"ticks_handled\":false", 1);
    assert_state_refused(
        &unhandled,
        "'cycle_tick' (output) was ticked by the last fmi3DoStep and is inactive",
    );
    let t = twin.time();
    assert!(!twin.do_step(t, H).unwrap().event_handling_needed);
    // After an ordinary step nothing was handled.
    let snap = twin.snapshot().unwrap();
    let plain = String::from_utf8(
        twin.serialize_snapshot("fmi3SerializeFMUState", &snap)
            .unwrap(),
    )
    .unwrap();
    let invented = plain.replacen("\"ticks_handled\":false", "\"ticks_handled\":true", 1);
    assert_ne!(invented, plain);
    assert_state_refused(
        &invented,
        "ticks_handled in Step Mode with no output clock the model ticked",
    );
    // A state after an ordinary step with the clock made active: refused, the clock named.
    let mut k = counter();
    let t = k.time();
    k.do_step(t, H).unwrap();
    let snap = k.snapshot().unwrap();
    let text = String::from_utf8(
        k.serialize_snapshot("fmi3SerializeFMUState", &snap)
            .unwrap(),
    )
    .unwrap();
    let tampered = text.replacen("\"clocks\":[false]", "\"clocks\":[true]", 1);
    assert_ne!(tampered, text);
    let mut j = counter();
    assert_eq!(
        j.deserialize_snapshot(tampered.as_bytes()).err(),
        Some(Refused::Error)
    );
    let m = j.sink().last();
    assert!(
        m.contains("'cycle_tick' (output)") && m.contains("did not tick"),
        "{m}"
    );
}

/// A counter's state bytes that a fresh counter must refuse, with `why` in its message.
fn assert_state_refused(bytes: &str, why: &str) {
    let mut j = counter();
    assert_eq!(
        j.deserialize_snapshot(bytes.as_bytes()).err(),
        Some(Refused::Error),
        "{why}"
    );
    let m = j.sink().last();
    assert!(m.contains(why), "{why}: {m}");
}
