//! FMU states of the FMI 3.0 layer (`fmi3_slave::fmu_state`) over the plant: a state saved in
//! Step Mode and in Event Mode continues bit for bit in another instance after a round trip
//! through the bytes; a tampered or foreign serialized state is refused with fmi3Error, the
//! field named and the instance in Terminated, from where a good state restores it.

use fmi2_slave::Vr;
use fmi3_slave::fmu_state::{max_state_bytes, STATE_FORMAT};
use fmi3_slave::{instantiation_token, Instance, Refused, State};
use fmu_plant::{vr, Plant, CYCLE_RESET};
use serde_json::Value;

use crate::messages::Sink;

type P3 = Instance<Plant, Sink>;

const H: f64 = 1e-5;

fn new3(event_mode_used: bool) -> P3 {
    Instance::new(
        "plant",
        instantiation_token::<Plant>(),
        Sink::default(),
        true,
        event_mode_used,
    )
    .unwrap_or_else(|(_, e)| panic!("{e}"))
}

fn stepping3() -> P3 {
    let mut p = new3(true);
    p.enter_initialization_mode(None, 0.0, None).unwrap();
    p.exit_initialization_mode().unwrap();
    p.update_discrete_states().unwrap();
    p.enter_step_mode().unwrap();
    p
}

const OUTPUTS: [Vr; 8] = [
    vr::X,
    vr::V,
    vr::ACC,
    vr::I,
    vr::MAGNETIC_FORCE,
    vr::DER_X,
    vr::DER_V,
    vr::DER_I,
];

fn voltage(k: usize) -> f64 {
    let p = fmu_plant::physics::Params::PAPER;
    p.coil_resistance * fmu_plant::START.i + 3.0 * (k as f64 * 0.7).sin()
}

/// Steps `from..to` with the voltage of each step and a cycle reset through the clock after
/// the steps in `boundaries`; the outputs (bits) after each.
fn run(p: &mut P3, from: usize, to: usize, boundaries: &[usize]) -> Vec<[u64; 9]> {
    let mut out = vec![];
    for k in from..to {
        p.set_float64(&[vr::U], &[voltage(k)]).unwrap();
        p.do_step(p.time(), H).unwrap();
        if boundaries.contains(&k) {
            p.enter_event_mode().unwrap();
            p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
            p.update_discrete_states().unwrap();
            p.enter_step_mode().unwrap();
        }
        let mut y = [0.0; 8];
        p.get_float64(&OUTPUTS, &mut y).unwrap();
        let mut r = [0];
        p.get_int32(&[vr::RESETS], &mut r).unwrap();
        let mut row = [0; 9];
        row[..8].copy_from_slice(&y.map(f64::to_bits));
        row[8] = r[0] as u64;
        out.push(row);
    }
    out
}

/// The bytes of `p`'s current state.
fn saved(p: &mut P3) -> Vec<u8> {
    let snap = p.snapshot().unwrap();
    p.serialize_snapshot("fmi3SerializeFMUState", &snap)
        .unwrap()
}

/// A fresh instance (instantiated only) with the state of `bytes`.
fn restored(bytes: &[u8]) -> P3 {
    let mut q = new3(true);
    let snap = q.deserialize_snapshot(bytes).unwrap();
    q.restore(&snap).unwrap();
    q
}

#[test]
fn a_state_saved_in_step_mode_continues_bit_for_bit_in_another_instance() {
    let boundaries = [6, 9];
    let mut p = stepping3();
    run(&mut p, 0, 5, &[]);
    let bytes = saved(&mut p);
    let reference = run(&mut p, 5, 12, &boundaries);
    let mut q = restored(&bytes);
    assert_eq!(q.state(), State::StepMode);
    assert_eq!(q.time(), 5.0 * H);
    let continued = run(&mut q, 5, 12, &boundaries);
    assert_eq!(reference, continued);
    // Two resets happened in the continuation (the comparison covers the clock path).
    assert_eq!(continued.last().unwrap()[8], 2);
    // The same state restored into the saving instance brings it back too.
    let snap = p.deserialize_snapshot(&bytes).unwrap();
    p.restore(&snap).unwrap();
    assert_eq!(run(&mut p, 5, 12, &boundaries), reference);
    // The serialized form is this layer's, not FMI 2.0's.
    let doc: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(doc["format"], STATE_FORMAT);
    assert!(
        bytes.len() < max_state_bytes::<Plant>() / 4,
        "{}",
        bytes.len()
    );
}

#[test]
fn a_state_saved_in_event_mode_with_the_clock_set_continues_bit_for_bit() {
    let mut p = stepping3();
    run(&mut p, 0, 4, &[]);
    p.enter_event_mode().unwrap();
    p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    // Saved with the event pending: fmi3GetFMUState evaluates it as a get would.
    let bytes = saved(&mut p);
    let finish = |p: &mut P3| {
        let mut on = [false];
        p.get_clock(&[CYCLE_RESET], &mut on).unwrap();
        assert!(on[0], "the clock is still active before the update");
        p.update_discrete_states().unwrap();
        p.enter_step_mode().unwrap();
        run(p, 4, 8, &[])
    };
    let reference = finish(&mut p);
    let mut q = restored(&bytes);
    assert_eq!(q.state(), State::EventMode);
    assert_eq!(finish(&mut q), reference);
    assert_eq!(reference[0][8], 1, "the reset of the event");
    // fmi3EnterStepMode still needs the update after the restore, as before the save.
    let mut r = restored(&bytes);
    assert_eq!(r.enter_step_mode(), Err(Refused::Error));
    assert!(r
        .sink()
        .last()
        .contains("fmi3UpdateDiscreteStates was not called"));
}

#[test]
fn a_state_saved_in_step_mode_after_a_set_keeps_the_get_after_set_rule() {
    let mut p = stepping3();
    run(&mut p, 0, 3, &[]);
    p.set_float64(&[vr::U], &[voltage(3)]).unwrap();
    let bytes = saved(&mut p);
    let mut q = restored(&bytes);
    let mut y = [0.0];
    assert_eq!(q.get_float64(&[vr::X], &mut y), Err(Refused::Error));
    let mut q = restored(&bytes);
    q.do_step(q.time(), H).unwrap();
    p.do_step(p.time(), H).unwrap();
    let (mut a, mut b) = ([0.0; 8], [0.0; 8]);
    p.get_float64(&OUTPUTS, &mut a).unwrap();
    q.get_float64(&OUTPUTS, &mut b).unwrap();
    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
}

#[test]
fn states_in_instantiated_initialization_and_terminated_round_trip() {
    let mut p = new3(true);
    p.set_float64(&[vr::MASS], &[0.04]).unwrap();
    let b0 = saved(&mut p);
    p.enter_initialization_mode(None, 0.5, Some(2.0)).unwrap();
    let b1 = saved(&mut p);
    p.exit_initialization_mode().unwrap();
    p.update_discrete_states().unwrap();
    p.enter_step_mode().unwrap();
    p.do_step(0.5, H).unwrap();
    p.terminate().unwrap();
    let b2 = saved(&mut p);
    for (bytes, state) in [
        (&b0, State::Instantiated),
        (&b1, State::InitializationMode),
        (&b2, State::Terminated),
    ] {
        let mut q = restored(bytes);
        assert_eq!(q.state(), state);
        if state != State::Instantiated {
            let mut m = [0.0];
            q.get_float64(&[vr::MASS], &mut m).unwrap();
            assert_eq!(m[0], 0.04);
        }
    }
}

/// The serialized state of a plant after 5 steps, in Step Mode, and in Event Mode after a reset.
fn documents() -> (Value, Value) {
    let mut p = stepping3();
    run(&mut p, 0, 5, &[]);
    let step: Value = serde_json::from_slice(&saved(&mut p)).unwrap();
    p.enter_event_mode().unwrap();
    p.set_clock(&[CYCLE_RESET], &[true]).unwrap();
    let event: Value = serde_json::from_slice(&saved(&mut p)).unwrap();
    (step, event)
}

/// `doc` changed by `edit` is refused by a fresh instance: fmi3Error, Terminated, the reason
/// logged containing `reason`; a good state restores the instance afterwards.
fn refused(doc: &Value, edit: impl Fn(&mut Value), reason: &str) {
    let mut bad = doc.clone();
    edit(&mut bad);
    assert_ne!(&bad, doc, "the edit for '{reason}' changed nothing");
    let mut q = new3(true);
    let r = q.deserialize_snapshot(&serde_json::to_vec(&bad).unwrap());
    assert_eq!(r.err(), Some(Refused::Error), "{reason}");
    assert_eq!(q.state(), State::Terminated, "{reason}");
    let m = q.sink().last();
    assert!(
        m.starts_with("[em_actuator] fmi3DeserializeFMUState: ") && m.contains(reason),
        "'{reason}' not in: {m}"
    );
    // From Terminated a state the importer saved before brings the instance back.
    let good = q
        .deserialize_snapshot(&serde_json::to_vec(doc).unwrap())
        .unwrap();
    q.restore(&good).unwrap();
    assert_ne!(q.state(), State::Terminated);
}

/// The index of a variable's slot in the values.
fn slot(vr: Vr) -> usize {
    vr as usize
}

#[test]
fn a_tampered_or_foreign_serialized_state_is_refused_with_the_field_named() {
    let (step, event) = documents();
    let x = slot(vr::X);
    let u = slot(vr::U);
    let mass = slot(vr::MASS);
    // The values against the model: an output the model does not give.
    refused(
        &step,
        |d| d["snapshot"]["values"]["real"][x] = Value::from(0.123),
        "its value of 'x' is not what its model state gives",
    );
    // A parameter outside its range, and one the model was not built with.
    refused(
        &step,
        |d| d["snapshot"]["values"]["real"][mass] = Value::from(-1.0),
        "'mass' = -1 is outside",
    );
    refused(
        &step,
        |d| d["snapshot"]["values"]["real"][mass] = Value::from(0.031),
        "mass",
    );
    // An input whose polynomial does not start at its value, or has a derivative.
    refused(
        &step,
        |d| d["snapshot"]["inputs"][u]["value"] = Value::from(99.0),
        "the input polynomial of 'u' starts at 99",
    );
    refused(
        &step,
        |d| d["snapshot"]["inputs"][u]["d1"] = Value::from(1.0),
        "'u' has derivatives: FMI 3.0 has no input derivatives",
    );
    // The time line.
    refused(
        &step,
        |d| d["snapshot"]["time"] = Value::from(-1.0),
        "is before start_time",
    );
    // FMI 3.0's own fields against the state.
    refused(
        &step,
        |d| d["snapshot"]["clocks"][0] = Value::from(true),
        "clock 'cycle_reset' (input) is active in Step Mode",
    );
    refused(
        &step,
        |d| d["snapshot"]["update_needed"] = Value::from(true),
        "update_needed in Step Mode",
    );
    refused(
        &step,
        |d| d["snapshot"]["state"] = Value::from("ContinuousTimeMode"),
        "Continuous-Time Mode, a Model Exchange state",
    );
    refused(
        &event,
        |d| d["snapshot"]["set_since_step"] = Value::from(true),
        "set_since_step in Event Mode",
    );
    refused(
        &event,
        |d| d["snapshot"]["event_base"] = Value::Null,
        "Event Mode without event_base",
    );
    refused(
        &event,
        |d| d["snapshot"]["event_mode_used"] = Value::from(false),
        "Event Mode but event_mode_used is false",
    );
    // The event evaluated again from the instant's model: its model must be the state's.
    refused(
        &event,
        |d| d["snapshot"]["clocks"][0] = Value::from(false),
        "its values are not those the event gives from event_base",
    );
    // A model and values that agree with each other (the FMI 2.0 checks pass) but not with
    // the event from the instant's model.
    let resets = slot(vr::RESETS);
    refused(
        &event,
        |d| {
            d["snapshot"]["model"]["resets"] = Value::from(7);
            d["snapshot"]["values"]["integer"][resets] = Value::from(7);
        },
        "its values are not those the event gives from event_base",
    );
    refused(
        &event,
        |d| d["snapshot"]["model"]["resets"] = Value::from(7),
        "its value of 'resets' is not what its model state gives",
    );
    refused(
        &event,
        |d| d["snapshot"]["event_base"]["last_cycle"] = Value::from(5),
        "its model is not the one the event gives from event_base",
    );
    refused(
        &event,
        |d| d["snapshot"]["event_base"]["max_substep"] = Value::from(1.0),
        "event_base: the model's max_substep = 1 s is not its parameter value",
    );
    // The envelope: another layer's format, another version, another build, another FMU.
    refused(
        &step,
        |d| d["format"] = Value::from(fmi2_slave::fmu_state::STATE_FORMAT),
        &format!(
            "format \"fmi2-slave FMU state\" version {v} is not 'fmi3-slave FMU state' version {v}",
            v = fmi3_slave::fmu_state::STATE_VERSION
        ),
    );
    let other = fmi3_slave::fmu_state::STATE_VERSION + 1;
    refused(
        &step,
        |d| d["version"] = Value::from(other),
        &format!("version {other} is not"),
    );
    refused(
        &step,
        |d| d["instantiation_token"] = Value::from("{0}"),
        "its model_identifier/instantiation_token name another FMU or another build",
    );
    refused(
        &step,
        |d| d["model_identifier"] = Value::from("cycle_counter"),
        "saved by 'cycle_counter'",
    );
    // Nothing is accepted and ignored: a field the state does not have, at any depth.
    refused(
        &step,
        |d| d["snapshot"]["model"]["extra"] = Value::from(1),
        "'/snapshot/model/extra' is not a field of this FMU's state",
    );
    refused(
        &step,
        |d| d["snapshot"]["extra"] = Value::from(1),
        "unknown field `extra`",
    );
    refused(
        &step,
        |d| {
            d["snapshot"]["values"]["real"]
                .as_array_mut()
                .unwrap()
                .pop();
        },
        "its values are not a table of",
    );
}

#[test]
fn bytes_that_are_no_state_are_refused_before_parsing_if_too_many() {
    let mut q = new3(true);
    assert_eq!(
        q.deserialize_snapshot(b"not json").err(),
        Some(Refused::Error)
    );
    assert!(q
        .sink()
        .last()
        .contains("not a serialized state of this FMU"));
    let mut q = new3(true);
    let huge = vec![b' '; max_state_bytes::<Plant>() + 1];
    assert_eq!(q.deserialize_snapshot(&huge).err(), Some(Refused::Error));
    assert!(
        q.sink().last().contains("more than the"),
        "{}",
        q.sink().last()
    );
}

#[test]
fn a_state_is_restored_only_with_the_same_event_mode_used() {
    let mut p = stepping3();
    let snap = p.snapshot().unwrap();
    // The counter has no clocks, so it can run without Event Mode; the plant cannot: an
    // instance of the plant with eventModeUsed = false does not exist. The check is on the
    // snapshot's flag.
    let mut other = snap.clone();
    other.event_mode_used = false;
    assert_eq!(p.restore(&other), Err(Refused::Error));
    assert!(p
        .sink()
        .last()
        .contains("event_mode_used = false is not this instance's eventModeUsed = true"));
    p.restore(&snap).unwrap();
    assert_eq!(p.state(), State::StepMode);
}
