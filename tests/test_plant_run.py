"""The plant running under fmpy's FMU2Slave: start state, equilibrium, cycle resets, input
derivatives, fmi2Reset, and fmpy's own simulate_fmu."""

from __future__ import annotations

import signal
from contextlib import contextmanager

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import FMI2_TERMINATED, H
from plant_reference import Params, rk4

P = Params()
X_START, V_START = 1e-5, 1e-4


def step(s, t: float, n: int = 1, h: float = H) -> float:
    for _ in range(n):
        s.fmu.doStep(t, h)
        t += h
    return t


@contextmanager
def time_limit(seconds: int):
    """Fail instead of hanging (simulate_fmu spins forever on a Discard without fmi2Terminated)."""

    def alarm(*_):
        raise TimeoutError(f"no result within {seconds} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# --- start state and equilibrium -----------------------------------------------------------


def test_start_state_balances_the_spring(plant):
    x, v, i = plant.state()
    i_start = plant.real("i_start")
    assert (x, v) == (X_START, V_START)
    assert i == i_start
    assert i_start == pytest.approx(P.holding_current(X_START), rel=1e-14)
    spring = P.spring_stiffness * (P.spring_rest_position - X_START)
    assert plant.real("magnetic_force") == pytest.approx(spring, rel=1e-12)
    # Only the damping of the start velocity accelerates the armature.
    assert plant.real("acc") == pytest.approx(-P.damping * V_START / P.mass, rel=1e-6, abs=1e-9)
    assert plant.integer("resets") == 0


def test_i_start_follows_the_true_spring(make_slave):
    """i_start balances the true stiffness spring_stiffness + delta_stiffness (docs/design.md, "The initial current")."""
    s = make_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_real(delta_stiffness=158.0, x_start=2e-5)  # +0.1 % stiffness
    i_start = s.real("i_start")  # get after set is legal in Initialization Mode
    s.fmu.exitInitializationMode()
    true = Params(spring_stiffness=1.58e5 + 158.0)
    assert i_start == pytest.approx(true.holding_current(2e-5), rel=1e-14)
    assert s.real("x") == 2e-5


def test_equilibrium_holds(make_slave):
    """At x_start with v_start = 0 and u = R i_start held the armature stays put. The equilibrium
    is open-loop unstable (pole at about +1.4e3 rad/s, docs/design.md "Units and scales"), so round-off grows like
    exp(1.4e3 t): over 10 ms it stays below 1e-10 m (measured: about 1e-12 m)."""
    s = make_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_real(v_start=0.0)
    i_start = s.real("i_start")
    s.set_real(u=P.coil_resistance * i_start)
    s.fmu.exitInitializationMode()
    t = 0.0
    worst = 0.0
    for _ in range(100):
        t = step(s, t, 10)
        x, v, i = s.state()
        worst = max(worst, abs(x - X_START))
        assert abs(v) < 1e-7
        assert i == pytest.approx(i_start, rel=1e-7)
    assert t == pytest.approx(0.01)
    assert worst < 1e-10, worst


def test_one_step_matches_an_independent_rk4(plant, make_slave):
    """The default error-controlled integrator against RK4 on 0.1 µs substeps (an independent,
    far finer solution) within the plant's 1e-9; the fixed-step option (integrator = 2) against
    the same RK4 on its 5 µs substeps, to the last digits."""
    x0 = plant.state()
    plant.set_real(u=3.0)
    plant.fmu.doStep(0.0, 1e-4)
    fine = rk4(P, x0, lambda t: 3.0, 0.0, 1e-4, max_substep=1e-7)
    for got, want in zip(plant.state(), fine):
        assert got == pytest.approx(want, rel=1e-9, abs=1e-15)
    fixed = make_slave(name="rk4")
    fixed.initialize(integrator=2)
    fixed.set_real(u=3.0)
    fixed.fmu.doStep(0.0, 1e-4)
    for got, want in zip(fixed.state(), rk4(P, x0, lambda t: 3.0, 0.0, 1e-4)):
        assert got == pytest.approx(want, rel=1e-11, abs=1e-15)


# --- cycle resets ----------------------------------------------------------------------------


def test_cycle_reset_returns_the_reset_state_after_that_step(make_slave):
    s = make_slave()
    s.initialize()
    start = s.state()
    s.set_real(u=0.0)  # no voltage: the current decays and the spring pulls the armature away
    t = step(s, 0.0, 200)
    drifted = s.state()
    assert abs(drifted[0] - start[0]) > 1e-6, drifted

    s.set_integer(cycle=1)
    s.fmu.doStep(t, H)
    t += H
    assert s.state() == start, "the outputs after the step that sees a new cycle must be the reset state"
    assert s.integer("resets") == 1
    events = [r for r in s.log if r.category == "logEvents"]
    assert any("cycle 0 -> 1" in r.message for r in events), s.messages()

    # The next step (cycle unchanged) starts from the reset state: it equals the first step of a
    # fresh instance under the same input, bit for bit.
    s.fmu.doStep(t, H)
    t += H
    assert s.integer("resets") == 1
    fresh = make_slave(name="fresh")
    fresh.initialize(u=0.0)
    fresh.fmu.doStep(0.0, H)
    assert s.state() == fresh.state()

    # Only a change counts, and any change counts once.
    s.set_integer(cycle=1)
    t = step(s, t)
    assert s.integer("resets") == 1
    s.set_integer(cycle=7)
    t = step(s, t)
    assert s.state() == start and s.integer("resets") == 2


def test_cycle_value_at_initialization_is_not_a_reset(make_slave):
    s = make_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_integer(cycle=5)
    s.fmu.exitInitializationMode()
    step(s, 0.0, 3)
    assert s.integer("resets") == 0
    assert s.state() != (X_START, V_START, s.real("i_start"))


def test_cycle_reset_in_each_of_several_cycles_repeats_the_trajectory(make_slave):
    """With the same input in every cycle, every cycle repeats the same trajectory exactly."""
    s = make_slave()
    s.initialize()
    i_start = s.real("i_start")
    s.set_real(u=P.coil_resistance * i_start)
    n = 100
    cycles = []
    t = 0.0
    for c in range(4):
        rows = []
        for k in range(n):
            if k == n - 1:
                s.set_integer(cycle=c + 1)  # raised for the step that ends at the cycle boundary
            s.fmu.doStep(t, H)
            t += H
            rows.append(s.state())
        cycles.append(rows)
        assert rows[-1] == (X_START, V_START, i_start)
    assert s.integer("resets") == 4
    assert all(c == cycles[0] for c in cycles[1:])


# --- input derivatives (docs/design.md, "Why the controller gives input derivatives") -----------------------------------------------------


def _at_equilibrium(make_slave, name="plant"):
    s = make_slave(name=name)
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_real(v_start=0.0)
    i_start = s.real("i_start")
    u_eq = P.coil_resistance * i_start
    s.set_real(u=u_eq)
    s.fmu.exitInitializationMode()
    t = step(s, 0.0, 10)  # leave t = 0 so that the polynomial's origin matters
    return s, u_eq, t


U1, U2 = 2e4, 4e8  # du/dt [V/s] and d2u/dt2 [V/s2]
HH = 1e-4  # a longer step, so that the extrapolation changes the current noticeably


@pytest.mark.parametrize("orders", [(1,), (2,), (1, 2)])
def test_input_derivatives_extrapolate_u_over_the_step(make_slave, orders):
    s, u_eq, t = _at_equilibrium(make_slave)
    x0 = s.state()
    d1 = U1 if 1 in orders else 0.0
    d2 = U2 if 2 in orders else 0.0
    s.set_real(u=u_eq)
    s.fmu.setRealInputDerivatives([s.vr["u"]] * len(orders), list(orders), [{1: U1, 2: U2}[o] for o in orders])
    s.fmu.doStep(t, HH)
    got = s.state()

    def u(tt):
        tau = tt - t
        return u_eq + d1 * tau + 0.5 * d2 * tau * tau

    want = rk4(P, x0, u, t, HH, max_substep=1e-7)
    held = rk4(P, x0, lambda tt: u_eq, t, HH, max_substep=1e-7)
    for g, w, c in zip(got, want, held):
        assert g == pytest.approx(w, rel=1e-9, abs=1e-16)
    # The derivatives matter: far more than the agreement above.
    assert abs(got[2] - held[2]) > 1e3 * abs(got[2] - want[2]) + 1e-6


def test_input_derivatives_equal_the_limit_of_finer_held_steps(make_slave):
    """One step with u, u', u'' equals N steps of h/N each holding the polynomial's value at the
    sub-step midpoint, in the limit N -> oo (the error falls like 1/N^2)."""
    a, u_eq, t = _at_equilibrium(make_slave, "derivatives")
    a.set_real(u=u_eq)
    a.fmu.setRealInputDerivatives([a.vr["u"], a.vr["u"]], [1, 2], [U1, U2])
    a.fmu.doStep(t, HH)
    with_derivatives = np.array(a.state())

    def held_steps(n):
        b, _, tb = _at_equilibrium(make_slave, f"held{n}")
        dt = HH / n
        for k in range(n):
            tau = (k + 0.5) * dt
            b.set_real(u=u_eq + U1 * tau + 0.5 * U2 * tau * tau)
            b.fmu.doStep(tb + k * dt, dt)
        state = np.array(b.state())
        b.free()
        return state

    c, _, tc = _at_equilibrium(make_slave, "held")
    c.fmu.doStep(tc, HH)
    held_only = np.array(c.state())

    scale = np.abs(with_derivatives - held_only)
    assert scale[2] > 1e-5  # the current: several tens of microampere
    errors = []
    for n in (5, 10, 20, 40):
        e = np.abs(held_steps(n) - with_derivatives)
        errors.append(e[2] / scale[2])
    assert errors[-1] < 1e-3, errors
    for coarse, fine in zip(errors, errors[1:]):
        assert fine < coarse / 3.0, errors  # second order: about 4x per halving


def test_setting_u_again_without_derivatives_zeroes_them(make_slave):
    s, u_eq, t = _at_equilibrium(make_slave)
    s.set_real(u=u_eq)
    s.fmu.setRealInputDerivatives([s.vr["u"]], [1], [U1])
    s.fmu.doStep(t, HH)
    t += HH
    x1 = s.state()
    s.set_real(u=u_eq + 1.0)
    s.fmu.doStep(t, HH)
    want = rk4(P, x1, lambda tt: u_eq + 1.0, t, HH)
    for g, w in zip(s.state(), want):
        assert g == pytest.approx(w, rel=1e-10, abs=1e-16)


# --- fmi2Reset -------------------------------------------------------------------------------


def test_fmi2_reset_returns_to_start_values_and_reinitializes(make_slave):
    s = make_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_real(x_start=3e-5, delta_stiffness=500.0, u=2.0)
    s.set_integer(cycle=3)
    s.fmu.exitInitializationMode()
    t = step(s, 0.0, 20)
    s.set_integer(cycle=4)
    step(s, t)
    assert s.integer("resets") == 1

    s.fmu.reset()
    # Back in Instantiated: a new experiment, from the model description's start values.
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    assert s.real("x_start", "delta_stiffness", "u") == [X_START, 0.0, 0.0]
    assert s.integer("cycle") == 0
    s.fmu.exitInitializationMode()
    assert s.state() == (X_START, V_START, pytest.approx(P.holding_current(X_START), rel=1e-14))
    assert s.integer("resets") == 0
    assert s.fmu.getRealStatus(2) == 0.0  # fmi2LastSuccessfulTime: time starts again
    t = step(s, 0.0, 20)  # the first step is at startTime again

    fresh = make_slave(name="fresh")
    fresh.initialize()
    step(fresh, 0.0, 20)
    assert s.state() == fresh.state()


def test_fmi2_reset_after_a_discard(make_slave):
    s = make_slave()
    s.initialize(u=1000.0)
    t = 0.0
    with pytest.raises(Exception):
        for _ in range(1000):
            t = step(s, t)
    assert s.fmu.getBooleanStatus(FMI2_TERMINATED)
    s.fmu.reset()
    s.initialize()
    step(s, 0.0, 5)
    fresh = make_slave(name="fresh")
    fresh.initialize()
    step(fresh, 0.0, 5)
    assert s.state() == fresh.state()


# --- fmpy's simulate_fmu ---------------------------------------------------------------------


def test_simulate_fmu_runs_the_plant(plant_fmu):
    """fmpy's own master: sets the start value of the input u in Instantiated (the layer is
    lenient there) and steps with the default step size 1e-5 s."""
    i_hold = P.holding_current(X_START)
    with time_limit(120):
        result = simulate_fmu(
            str(plant_fmu),
            stop_time=0.005,
            start_values={"u": P.coil_resistance * i_hold, "v_start": 0.0},
            output=["x", "v", "i", "resets"],
        )
    assert result["time"][0] == 0.0
    assert result["time"][-1] == pytest.approx(0.005)
    assert len(result) == 501
    assert np.max(np.abs(result["x"] - X_START)) < 1e-10
    assert np.all(result["resets"] == 0)


def test_simulate_fmu_stops_at_the_discard(plant_fmu):
    """A voltage of 1 kV pulls the armature onto the magnet within a fraction of a millisecond:
    the FMU answers fmi2Discard with fmi2Terminated = true and simulate_fmu stops there."""
    with time_limit(120):
        result = simulate_fmu(str(plant_fmu), stop_time=0.01, start_values={"u": 1000.0}, output=["x"])
    assert result["time"][-1] < 0.001
    assert result["x"][-1] < 0.0
    assert np.all(result["x"] > -P.coil_b)


# --- logging, several instances, start time ------------------------------------------------


def test_event_logging_follows_set_debug_logging(make_slave):
    s = make_slave(logging_on=False)
    s.initialize()
    s.set_integer(cycle=1)
    t = step(s, 0.0)
    assert not [r for r in s.log if r.category == "logEvents"]
    s.fmu.setDebugLogging(True, ["logEvents"])
    s.set_integer(cycle=2)
    t = step(s, t)
    events = [r for r in s.log if r.category == "logEvents"]
    assert len(events) == 1 and "cycle 1 -> 2" in events[0].message and events[0].status == 0
    s.fmu.setDebugLogging(False, [])
    s.set_integer(cycle=3)
    step(s, t)
    assert len([r for r in s.log if r.category == "logEvents"]) == 1
    assert s.integer("resets") == 3


def test_instances_are_independent(make_slave):
    """Two instances in one process, stepped in turn, equal each one run alone."""
    a, b = make_slave(name="a"), make_slave(name="b")
    a.initialize(u=3.0)
    b.initialize(u=4.0, x_start=2e-5)
    t = 0.0
    for _ in range(50):
        a.fmu.doStep(t, H)
        b.fmu.doStep(t, H)
        t += H
    alone_a, alone_b = make_slave(name="alone_a"), make_slave(name="alone_b")
    alone_a.initialize(u=3.0)
    step(alone_a, 0.0, 50)
    alone_b.initialize(u=4.0, x_start=2e-5)
    step(alone_b, 0.0, 50)
    assert a.state() == alone_a.state()
    assert b.state() == alone_b.state()


def test_start_time_other_than_zero(make_slave):
    """A held input makes the plant time-invariant: starting at t = 2.5 s gives the same
    trajectory; the input polynomial starts at startTime."""
    s = make_slave()
    s.initialize(start_time=2.5, u=3.0)
    step(s, 2.5, 20)
    ref = make_slave(name="ref")
    ref.initialize(u=3.0)
    step(ref, 0.0, 20)
    assert s.state() == ref.state()
    assert s.fmu.getRealStatus(2) == pytest.approx(2.5 + 20 * H)
    assert s.fmu.getBooleanStatus(FMI2_TERMINATED) is False


def test_a_ramp_is_followed_with_input_derivatives(make_slave, plant_fmu):
    """A master that forwards the slope of u(t) = u_eq + 200 V/s * t through
    fmi2SetRealInputDerivatives makes the plant follow the continuous ramp to round-off;
    holding u over each step (what simulate_fmu does with a tabulated input) lags behind.

    (fmpy 0.3.32's simulate_fmu(set_input_derivatives=True) cannot be used for this: it keeps
    the derivatives in a fixed array of 9 and fails with "Can only assign sequence of same
    size" for an FMU with one continuous input.)"""
    u_eq = P.coil_resistance * P.holding_current(X_START)
    slope = 200.0
    n = 200

    def run(derivatives: bool):
        s = make_slave(name=f"ramp{derivatives}")
        s.initialize(v_start=0.0)
        t = 0.0
        for k in range(n):
            s.set_real(u=u_eq + slope * t)
            if derivatives:
                s.fmu.setRealInputDerivatives([s.vr["u"]], [1], [slope])
            s.fmu.doStep(t, H)
            t += H
        return s.state()

    ref = (X_START, 0.0, P.holding_current(X_START))
    t = 0.0
    for _ in range(n):
        ref = rk4(P, ref, lambda tt: u_eq + slope * tt, t, H)
        t += H
    with_d, held = run(True), run(False)
    assert with_d[2] == pytest.approx(ref[2], rel=1e-10)
    assert with_d[0] == pytest.approx(ref[0], rel=1e-7)
    assert abs(held[2] - ref[2]) > 100 * abs(with_d[2] - ref[2])

    # The same held input through simulate_fmu with a tabulated signal.
    signals = np.array([(0.0, u_eq), (1.0, u_eq + slope)], dtype=[("time", np.float64), ("u", np.float64)])
    with time_limit(120):
        result = simulate_fmu(
            str(plant_fmu), stop_time=n * H, output_interval=H, input=signals, start_values={"v_start": 0.0}, output=["x", "i"]
        )
    assert result["time"][-1] == pytest.approx(n * H)
    assert result["i"][-1] == pytest.approx(held[2], rel=1e-9)
