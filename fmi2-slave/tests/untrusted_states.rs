//! Serialized FMU states from outside (fmi2DeSerializeFMUstate): a refused one is fmi2Error
//! and the Error state like every other fmi2Error (FMI 2.0.5 §2.1.3; crate::fmu_state says
//! why not fmi2Discard), from every state the call is allowed in; the instance recovers with
//! fmi2SetFMUstate. Nothing the state would accept and ignore is accepted: no unknown field
//! (however deep or long), no value in an unused slot, no more bytes than a state of the
//! model may have (checked before parsing).

use crate::common::*;
use fmi2_slave::fmu_state::{honest_state_bytes, max_state_bytes, STATE_SIZE_FACTOR};
use fmi2_slave::{Refused, State};

/// An instance in `s` (reachable by calls) and a state serialized in Step Mode.
fn in_state(s: State) -> Inst {
    let mut i = new_instance();
    if s == State::Instantiated {
        return i;
    }
    i.setup_experiment(None, 0.0, None).unwrap();
    i.enter_initialization_mode().unwrap();
    if s == State::InitializationMode {
        return i;
    }
    i.exit_initialization_mode().unwrap();
    if s == State::StepComplete {
        return i;
    }
    i.do_step(0.0, 0.1).unwrap();
    assert_eq!(s, State::Terminated);
    i.terminate().unwrap();
    i
}

fn honest() -> (serde_json::Value, Vec<u8>) {
    let mut i = stepping(0.0);
    i.do_step(0.0, 0.1).unwrap();
    let s = i.snapshot().unwrap();
    let b = i.serialize_snapshot(&s).unwrap();
    (serde_json::from_slice(&b).unwrap(), b)
}

#[test]
fn a_refused_state_is_an_error_and_the_error_state_from_every_state() {
    for start in [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::Terminated,
    ] {
        let mut i = in_state(start);
        let saved = i.snapshot().unwrap();
        assert_eq!(
            i.deserialize_snapshot(b"{\"format\": 1}").err(),
            Some(Refused::Error),
            "{start:?}"
        );
        assert!(i.sink().last().contains("fmi2DeSerializeFMUstate"));
        assert_eq!(i.state(), State::Error, "from {start:?}");
        // Nothing that changes the simulation is accepted afterwards.
        assert!(i.do_step(0.0, 0.1).is_err(), "{start:?}");
        assert!(i.set_real(&[U], &[1.0]).is_err(), "{start:?}");
        assert!(i.setup_experiment(None, 0.0, None).is_err(), "{start:?}");
        assert!(i.enter_initialization_mode().is_err(), "{start:?}");
        assert!(i.exit_initialization_mode().is_err(), "{start:?}");
        assert!(i.terminate().is_err(), "{start:?}");
        assert_eq!(i.state(), State::Error);
        // A state saved before recovers it, exactly where it was.
        i.restore(&saved).unwrap();
        assert_eq!(i.state(), start);
        assert_eq!(i.values(), &saved.values);
    }
    // Stepping on after the recovery is the same as never having been refused.
    let mut a = stepping(0.0);
    let mut b = stepping(0.0);
    let saved = a.snapshot().unwrap();
    let _ = a.deserialize_snapshot(b"");
    a.restore(&saved).unwrap();
    for k in 0..5 {
        for i in [&mut a, &mut b] {
            i.set_real(&[U], &[1.0 + k as f64]).unwrap();
            i.do_step(0.1 * k as f64, 0.1).unwrap();
        }
        assert_eq!(a.values(), b.values());
    }
}

#[test]
fn unknown_fields_are_refused_by_name_at_any_depth() {
    let (good, _) = honest();
    for (at, key, value) in [
        ("", "comment", serde_json::json!("x")),
        ("/snapshot", "extra", serde_json::json!([1, 2, 3])),
        ("/snapshot/model", "unused", serde_json::json!(1.5)),
        ("/snapshot/inputs/3", "d3", serde_json::json!(0.0)),
    ] {
        let mut v = good.clone();
        v.pointer_mut(at)
            .and_then(|o| o.as_object_mut())
            .unwrap_or_else(|| panic!("no object at {at}"))
            .insert(key.into(), value);
        let mut i = stepping(0.0);
        assert_eq!(
            i.deserialize_snapshot(&serde_json::to_vec(&v).unwrap())
                .err(),
            Some(Refused::Error),
            "{at}/{key}"
        );
        let m = i.sink().last();
        assert!(
            m.contains(&format!("'{at}/{key}' is not a field")),
            "{at}/{key}: {m}"
        );
    }
}

#[test]
fn deep_long_and_padded_states_are_refused() {
    let (good, bytes) = honest();
    let limit = max_state_bytes::<TestModel>();
    assert_eq!(limit, STATE_SIZE_FACTOR * honest_state_bytes::<TestModel>());
    assert!(
        bytes.len() * 2 < honest_state_bytes::<TestModel>(),
        "an honest state ({} bytes) is well within its bound ({})",
        bytes.len(),
        honest_state_bytes::<TestModel>()
    );
    let text = serde_json::to_string(&good).unwrap();
    let splice = |what: &str| {
        let mut v = good.clone();
        v["snapshot"]
            .as_object_mut()
            .unwrap()
            .insert("extra".into(), serde_json::json!("PLACEHOLDER"));
        serde_json::to_string(&v)
            .unwrap()
            .replacen("\"PLACEHOLDER\"", what, 1)
            .into_bytes()
    };
    let deep = |n: usize| "[".repeat(n) + &"]".repeat(n);
    let mut padded = text.clone().into_bytes();
    padded.resize(limit + 1, b' ');
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("a 200-deep array", splice(&deep(200)), "recursion limit"),
        ("a 1e6-deep array", splice(&deep(1_000_000)), "bytes"),
        (
            "a long string",
            splice(&format!("\"{}\"", "s".repeat(limit))),
            "bytes",
        ),
        ("whitespace", padded, "bytes"),
        ("a short unknown string", splice("\"s\""), "not a field"),
    ];
    for (what, bad, word) in cases {
        let mut i = stepping(0.0);
        assert_eq!(
            i.deserialize_snapshot(&bad).err(),
            Some(Refused::Error),
            "{what}"
        );
        let m = i.sink().last();
        assert!(m.contains(word), "{what}: {m:.300}");
        assert!(
            m.len() < 1000,
            "{what}: the message quotes no more than an excerpt"
        );
    }
    // At the bound exactly, whitespace is still JSON: accepted.
    let mut at_bound = text.into_bytes();
    at_bound.resize(limit, b' ');
    stepping(0.0).deserialize_snapshot(&at_bound).unwrap();
}

#[test]
fn values_in_unused_slots_are_refused() {
    let (good, _) = honest();
    for (slot, vr, value) in [
        ("string", U, serde_json::json!("z".repeat(1000))),
        ("real", LABEL, serde_json::json!(1.0)),
        ("integer", GAIN, serde_json::json!(7)),
        ("boolean", Y, serde_json::json!(true)),
    ] {
        let mut v = good.clone();
        v["snapshot"]["values"][slot][vr as usize] = value;
        let mut i = stepping(0.0);
        assert_eq!(
            i.deserialize_snapshot(&serde_json::to_vec(&v).unwrap())
                .err(),
            Some(Refused::Error),
            "{slot} of {vr}"
        );
        let m = i.sink().last();
        assert!(m.contains("unused slots"), "{slot} of {vr}: {m}");
    }
}
