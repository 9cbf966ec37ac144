"""The plant, the controller and the counter as FMI 2.0 Model Exchange, simulated by fmpy (CVode): the plant
under an input signal of the user's, the same run as Co-Simulation, the air gap's event, the
controller alone under given plant signals (its cycle-end time events), the counter's time
events."""

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import FMU_PATHS, PLANT_ID, CONTROLLER_ID, COUNTER_ID

# A voltage the user might give: 2 V for 10 ms, then 0 V (the armature is released and swings
# on the spring), piecewise constant so that a Co-Simulation master holding it is exact.
SIGNAL = np.array([(0.0, 2.0), (0.01, 2.0), (0.01, 0.0), (0.05, 0.0)], dtype=[("time", float), ("u", float)])


def unique_last(r):
    """The result at each time once (an event time is recorded before and after the event)."""
    t = r["time"]
    keep = np.append(t[1:] != t[:-1], True)
    return r[keep]


def plant(fmi_type, **kw):
    return simulate_fmu(str(FMU_PATHS[PLANT_ID]), fmi_type=fmi_type, stop_time=0.05, input=SIGNAL,
                        output=["x", "v", "i", "acc", "resets"], output_interval=1e-4, **kw)


def test_plant_as_model_exchange_follows_its_input():
    r = plant("ModelExchange", relative_tolerance=1e-10)
    assert np.all(np.isfinite(r["x"])) and np.all(np.isfinite(r["i"]))
    # Released at 10 ms the armature leaves the magnet and swings about x0 = 8 mm.
    assert r["x"].max() > 8e-3
    t, i = r["time"], r["i"]
    # Under 2 V the current decays towards u/R = 0.33 A; after the step to 0 V towards 0.
    assert i[t <= 0.01][-1] < i[0]
    assert i[-1] < 0.05


def test_plant_model_exchange_matches_co_simulation():
    """The same input through both interfaces: x within 1e-8 of its range. Measured (CVode at
    rtol 1e-12 against the plant's DOP853 at its default rtol 1e-8, communication step 0.1 ms):
    4.5e-10 of the range; 1.3e-8 at CVode rtol 1e-10, 9.6e-7 at 1e-8."""
    me = unique_last(plant("ModelExchange", relative_tolerance=1e-12))
    cs = unique_last(plant("CoSimulation", step_size=1e-4))
    assert np.allclose(me["time"], cs["time"], rtol=0, atol=1e-12)
    span = cs["x"].max() - cs["x"].min()
    err = np.max(np.abs(me["x"] - cs["x"])) / span
    assert err < 1e-8, err


# The cycle reset at an event is tested in fmu-plant/tests/model_exchange.rs: fmpy 0.3.32's
# CVode root function applies every input, the discrete `cycle` too, in Continuous-Time Mode,
# where FMI 2.0.5 §3.2.3 does not allow fmi2SetInteger and the plant refuses it (fmi2Error).


# fmpy's CVode callback raises FMICallException (the Discard) inside a ctypes callback, which
# Python reports as an unraisable exception: that is the behaviour under test, not a warning.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_plant_gap_closing_stops_with_a_message_and_no_nan():
    """A large voltage pulls the armature onto the magnet. The plant answers a state with the
    gap closed with fmi2Discard on fmi2GetDerivatives (FMI 2.0.5 §3.2.2 allows it; a NaN is
    never passed on) and names the reason. fmpy 0.3.32's CVode treats a discarded right-hand
    side as unrecoverable instead of retrying a shorter step, so the run stops there with the
    plant's reason in the log (measured: at t = 0.31 ms under 200 V)."""
    messages = []
    sig = np.array([(0.0, 200.0), (0.05, 200.0)], dtype=[("time", float), ("u", float)])
    with pytest.raises(Exception, match="right-hand side"):
        simulate_fmu(str(FMU_PATHS[PLANT_ID]), fmi_type="ModelExchange", stop_time=0.05, input=sig,
                     output=["x", "i"], relative_tolerance=1e-8,
                     logger=lambda *args: messages.append(args[-1].decode() if isinstance(args[-1], bytes) else str(args[-1])))
    assert any("air gap" in m and "armature reached the magnet" in m for m in messages), messages[-5:]
    assert not any("nan" in m.lower() for m in messages)


def test_counter_time_events_at_cycle_boundaries():
    r = simulate_fmu(str(FMU_PATHS[COUNTER_ID]), fmi_type="ModelExchange", stop_time=0.35,
                     start_values={"cycle_time": 0.1}, output=["cycle"], output_interval=0.01)
    t, c = r["time"], r["cycle"]
    for k in (1, 2, 3):
        at = np.flatnonzero(np.isclose(t, 0.1 * k, rtol=0, atol=1e-12))
        assert len(at) == 2, (k, t[np.abs(t - 0.1 * k) < 0.02])
        assert c[at[0]] == k - 1 and c[at[1]] == k
    assert c[-1] == 3
    assert np.all(np.diff(c) >= 0)


def test_controller_alone_as_model_exchange_runs_its_cycles():
    """The controller alone as Model Exchange under fmpy (CVode) with the plant's reset state as
    its input: u is the law at the inputs and the reference time, the cycle end a time event
    at t_f where Q is taken and the reference restarts (cost_kind 2: the integral cost is the
    continuous state, restarted at each event)."""
    t_f = 0.1
    # The plant's reset state (x_start, v_start, i_start, acc 0 balanced) held: the error
    # grows as the reference moves away from it.
    sig = np.array([(0.0, 1e-5, 1e-4, 0.0, 0.5), (0.25, 1e-5, 1e-4, 0.0, 0.5)],
                   dtype=[("time", float), ("x", float), ("v", float), ("acc", float), ("i", float)])
    r = simulate_fmu(str(FMU_PATHS[CONTROLLER_ID]), fmi_type="ModelExchange", stop_time=0.25, input=sig,
                     start_values={"cycle_time": t_f, "learning": False, "cost_kind": 2},
                     output=["u", "x_ref", "Q", "iteration", "cost_integral"], output_interval=1e-3,
                     relative_tolerance=1e-8)
    t = r["time"]
    assert np.all(np.isfinite(r["u"]))
    # Two time events at t_f and 2 t_f, each recorded before and after.
    for k in (1, 2):
        at = np.flatnonzero(np.isclose(t, k * t_f, rtol=0, atol=1e-12))
        assert len(at) == 2, (k, t[np.abs(t - k * t_f) < 2e-3])
        before, after = at
        assert r["iteration"][before] == k - 1 and r["iteration"][after] == k
        # Q is the integral at the event, which then restarts from 0.
        assert r["cost_integral"][before] > 0
        assert r["Q"][after] == pytest.approx(r["cost_integral"][before], rel=1e-6)
        assert r["cost_integral"][after] == 0
        # The reference restarts: x_ref back at 0 after the event.
        assert r["x_ref"][before] == pytest.approx(5e-4) and r["x_ref"][after] == 0
    # Between events the reference follows the same motion: x_ref(0.05) = x_ref(0.15) = x_f/2.
    for tm in (0.05, 0.15):
        k = np.argmin(np.abs(t - tm))
        assert r["x_ref"][k] == pytest.approx(2.5e-4, rel=1e-6)
