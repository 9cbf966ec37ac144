"""The fmpy master (em_mes.master on the loop of em_mes.loop) and the main job (em_mes.experiment)."""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

from em_mes import experiment, master, paths
from em_mes.loop import TRACE_COLUMNS
from em_mes.master import FmuCallError, Scenario, StrictViolation

PAPER = Scenario.load(ROOT / "scenarios" / "paper.json")


@pytest.fixture(scope="module")
def fmus():
    """Both FMUs packaged (the packager is fast when nothing changed)."""
    subprocess.run(["cargo", "run", "--release", "-q", "-p", "tools", "--bin", "fmu-pack", "--", "build"], cwd=ROOT, check=True)
    return paths.plant_fmu(), paths.controller_fmu()


def passive(**changes) -> Scenario:
    return PAPER.with_(controller={"learning": False}, **changes)


def test_one_cycle_matches_the_monolithic_reference(fmus, tmp_path):
    """A single cycle through the master at h = 1e-5 s follows the continuous loop within
    0.5 % of each signal's range (x, v, i, u), and Q agrees closely."""
    sc = passive(cycles=1, step_size=1e-5, record_every=100, record_cycles=[])
    ref = experiment.monolithic(sc, tmp_path / "ref", output_dt=1e-3)
    res = master.run(sc, strict=True, progress=False)
    dev = experiment.deviation(res.trace, ref["trace"])
    assert max(dev.values()) < 5e-3, dev
    # Measured: about 1.4e-5 of the range; assert with a margin that still catches a held input.
    assert max(dev.values()) < 1e-4, dev
    q, q_ref = res.cycles[0].Q, ref["cycles"][0]["Q"]
    assert abs(q - q_ref) / q_ref < 1e-4, (q, q_ref)


def test_learning_off_gives_the_same_cost_every_cycle(fmus):
    res = master.run(passive(cycles=3, step_size=1e-4, record_every=0), strict=True, progress=False)
    q = res.q()
    # Every cycle after the first repeats bit for bit (the FMUs run on their own clocks and the
    # reference on a per-cycle clock). The first differs slightly: at initialization the step is
    # not known yet, so the controller's first output derivatives are the Taylor ones.
    assert q[1:] == [q[1]] * (len(q) - 1), q
    assert math.isclose(q[0], q[1], rel_tol=1e-5), q
    gains = {(c.K1, c.K2, c.K3, c.k) for c in res.cycles}
    assert gains == {(-500.0, -125.0, -26.0, 1.0)}
    assert not any(c.gains_rejected for c in res.cycles)


def test_learning_lowers_the_cost(fmus):
    """The paper's law with the safeguard, on the paper's scenario: Q falls well below Q(1)."""
    res = master.run(PAPER.with_(cycles=14, step_size=1e-4, record_every=0), strict=True, progress=False)
    q = res.q()
    assert min(q[1:]) < 0.1 * q[0], q
    # The safeguard refused the paper's first dithered gains (-300, -5, -6, 1.2).
    first = res.cycles[0]
    assert first.gains_rejected
    assert (first.K1_candidate, first.K2_candidate, first.K3_candidate) == pytest.approx((-300, -5, -6))
    assert (first.K1, first.K2, first.K3, first.k) == (-500.0, -125.0, -26.0, 1.0)


def test_strict_mode_sees_every_call_and_no_illegal_one(fmus):
    res = master.run(passive(cycles=1, step_size=1e-4, record_every=0), strict=True, progress=False)
    calls = res.strict_calls
    steps = 10_000
    assert calls["plant"]["fmi2DoStep"] == steps and calls["controller"]["fmi2DoStep"] == steps
    assert calls["plant"]["fmi2SetRealInputDerivatives"] == steps + 1
    assert calls["controller"]["fmi2GetRealOutputDerivatives"] == steps + 1


def test_strict_mode_refuses_illegal_calls(fmus):
    """The checker can fail: get after set without doStep, set of a fixed parameter after
    initialization, doStep that does not continue the last step."""
    fmu = master.Fmu(paths.plant_fmu(), "plant", strict=True)
    try:
        fmu.setup(0.0, None)
        with pytest.raises(StrictViolation, match="fmi2GetReal .*not allowed"):
            fmu.get("x")  # in Instantiated
        fmu.enter_init()
        fmu.exit_init()
        fmu.set("u", 1.0)
        with pytest.raises(StrictViolation, match="after fmi2SetXXX without fmi2DoStep"):
            fmu.get("x")
        with pytest.raises(StrictViolation, match="'mass'"):
            fmu.set("mass", 0.3)
        step = fmu.stepper()
        step(0.0, 1e-5)
        with pytest.raises(StrictViolation, match="does not continue"):
            step(5e-5, 1e-5)
    finally:
        fmu.slave.freeInstance()


def test_errors_name_the_fmu_the_call_and_the_variable(fmus):
    sc = passive(cycles=1, step_size=1e-4, record_every=0).with_(controller={"cost_kind": 7})
    with pytest.raises(FmuCallError) as err:
        master.run(sc, progress=False)
    text = str(err.value)
    # The code parameter declares its range: the set itself is refused.
    assert "controller" in text and "fmi2SetInteger(cost_kind)" in text and "outside [1, 2]" in text, text
    # A value the FMU can only refuse when it computes its initial values: x_start beyond
    # the spring's rest position.
    with pytest.raises(FmuCallError) as err:
        master.run(passive(cycles=1, step_size=1e-4).with_(plant={"x_start": 9e-3}), progress=False)
    text = str(err.value)
    assert "plant" in text and "fmi2GetReal(x, v, acc, i)" in text and "i_start" in text, text
    with pytest.raises(FmuCallError) as err:
        master.run(passive(cycles=1, step_size=1e-4).with_(plant={"mass": -1.0}), progress=False)
    assert "plant" in str(err.value) and "fmi2SetReal(mass)" in str(err.value), str(err.value)


def test_scenario_files_round_trip_and_reject_unknown_keys(tmp_path):
    path = tmp_path / "s.json"
    PAPER.save(path)
    assert Scenario.load(path) == PAPER
    data = json.loads(path.read_text())
    data["stepsize"] = 1e-5
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="stepsize"):
        Scenario.load(path)


def test_the_main_job_writes_csv_json_figures_and_summary(fmus, tmp_path):
    assert experiment.main([str(ROOT / "scenarios" / "paper_regime.json"), "--large", str(ROOT / "scenarios" / "paper.json"),
                            "--engines", "--engine-steps", "5e-4,2e-4", "--out", str(tmp_path), "--cycles", "2",
                            "--quiet"]) == 0
    for name in ("position_velocity.png", "velocity_zoom.png", "current_voltage.png", "cost.png", "gains.png",
                 "convergence.png", "large_uncertainty.png", "engines.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
    for run in ("passive", "learning"):
        cycles = master.read_cycles(tmp_path / run / "cycles.csv")
        assert [c["cycle"] for c in cycles] == [1.0, 2.0]
        trace = master.read_trace(tmp_path / run / "trace.csv")
        assert set(TRACE_COLUMNS) <= set(trace) and len(trace["t"]) > 1000
        info = json.loads((tmp_path / run / "run.json").read_text())
        assert info["scenario"]["plant"]["delta_stiffness"] == 2.0  # the paper's regime leads
        assert info["fmus"]["plant"]["guid"].startswith("{")
    for k in (1, 2, 3):
        assert len(master.read_cycles(tmp_path / "large" / f"learner{k}" / "cycles.csv")) == 2
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["passive"]["Q_first"] == pytest.approx(0.7043, rel=1e-3)
    assert len(summary["claims"]) == 6 and "paper_exact" in summary
    text = (tmp_path / "summary.md").read_text()
    assert "| Q(1) |" in text and "## The paper's claims in the paper's regime" in text
    assert "## The large uncertainty" in text and "## Co-simulation engines" in text
    # The engines' table at the steps asked for (test_engines.py checks their accuracy at the
    # others): 5e-4 s fails the criteria, so the engines' SSP takes 2e-4 s; fmpy's simulate_ssp
    # runs at the one of its steps among them.
    engines = summary["engines"]
    assert {(r["engine"], r["h"]) for r in engines["rows"]} == {
        ("libcosim", 5e-4), ("libcosim", 2e-4), ("ecos", 5e-4), ("ecos", 2e-4), ("fmpy", 2e-4)}
    assert engines["step_size"] == 2e-4 and len(engines["learning"]["ecos"]["Q"]) == 2


@pytest.mark.slow
def test_full_40_cycle_run_of_the_paper_scenario(fmus, tmp_path):
    """The whole experiment: 40 cycles passive and learning at the scenario's step."""
    runs = experiment.run_pair(PAPER, tmp_path, progress=False)
    qp, ql = runs["passive"].q(), runs["learning"].q()
    assert len(qp) == len(ql) == 40
    assert qp[1:] == [qp[1]] * 39 and math.isclose(qp[0], qp[1], rel_tol=1e-5)
    assert np.median(ql[-10:]) < 0.1 * ql[0], ql
    assert all(math.isfinite(c.K1) for c in runs["learning"].cycles)
