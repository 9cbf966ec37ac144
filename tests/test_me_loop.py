"""The masters' Model Exchange loop: the fmpy master (em_mes.me_loop: FMU2Model, scipy DOP853
stepped one step at a time) and the native master (`native-master run --interface me`:
cosim::MeLoop, ode_solvers' DOP853) against the monolithic reference (the Rust `reference`
binary, DOP853 at rtol 1e-11) and against each other, and the ME loop's refusals."""

from __future__ import annotations

import json

import numpy as np
import pytest

from em_mes import experiment, master
from em_mes.fmu import Fmu
from em_mes.me_loop import MeFmu
from em_mes.scenario import Scenario
from conftest import FMU_PATHS, PLANT_ID
from test_native_master import ROOT, build_native_master, run_native

PAPER = ROOT / "scenarios" / "paper.json"


@pytest.fixture(scope="module")
def native_master():
    return build_native_master()


def passive(name: str) -> Scenario:
    sc = Scenario.load(ROOT / "scenarios" / name)
    return sc.with_(cycles=1, controller={"learning": False}, record_cycles=[],
                    record_every=max(1, round(1e-3 / sc.step_size)))


@pytest.mark.parametrize("name", ["paper.json", "paper_regime.json"])
def test_a_passive_cycle_through_model_exchange_matches_the_reference(name, tmp_path):
    """Q within 1e-6 relative and x, v, i, u within 1e-6 of their range, every millisecond (the
    issue's target; measured ~1e-10 and ~1e-8: scipy's DOP853 against ode_solvers' at the same
    rtol, the kinked right-hand side's floor)."""
    sc = passive(name)
    ref = experiment.monolithic(sc, tmp_path / "reference", output_dt=1e-3)
    q_ref = ref["cycles"][0]["Q"]
    res = master.run(sc, progress=False, interface="me")
    q = res.cycles[0].Q
    assert abs(q - q_ref) / q_ref < 1e-6, (q, q_ref)
    assert len(res.trace["t"]) == 999
    dev = experiment.deviation(res.trace, ref["trace"])
    assert max(dev.values()) < 1e-6, dev
    assert res.timing["interface"] == "ModelExchange"
    assert res.timing["stats"]["time_events"] == 1 and res.timing["stats"]["state_events"] == 0


def test_learning_through_model_exchange_follows_the_reference_and_the_native_master(native_master, tmp_path):
    """Six learning cycles of paper.json: the fmpy ME loop, the native ME loop and the reference
    agree to 1e-6 relative per cycle (before the learning amplifies the integrators' ~1e-9
    differences: see fmu-controller/tests/me_loop.rs); the native run writes its interface and
    solver statistics in run.json."""
    sc = Scenario.load(PAPER).with_(cycles=6, record_every=0, record_cycles=[])
    path = tmp_path / "six.json"
    sc.save(path)
    ref = experiment.monolithic(sc, tmp_path / "reference")
    q_ref = [c["Q"] for c in ref["cycles"]]
    q_py = master.run(sc, progress=False, interface="me").q()
    run_native(native_master, "run", path, "--interface", "me", "--quiet", "--out", tmp_path / "native")
    q_native = [c["Q"] for c in master.read_cycles(tmp_path / "native" / "cycles.csv")]
    for q in (q_py, q_native):
        assert len(q) == 6
        rel = np.abs(np.array(q) - q_ref) / np.array(q_ref)
        assert rel.max() < 1e-6, rel
    assert q_py[-1] < 0.5 * q_py[0], "the gains were learned"
    info = json.loads((tmp_path / "native" / "run.json").read_text())
    assert info["interface"] == "ModelExchange"
    assert info["model_exchange"]["stats"]["time_events"] == 6
    assert info["model_exchange"]["options"]["rtol"] == 1e-11


def test_the_model_exchange_calls_need_a_model_exchange_instance():
    cs = Fmu(FMU_PATHS[PLANT_ID], "plant")
    try:
        with pytest.raises(ValueError, match="not as Model Exchange"):
            MeFmu(cs)
    finally:
        cs.close()
    with pytest.raises(ValueError, match="strict mode"):
        Fmu(FMU_PATHS[PLANT_ID], "plant", strict=True, interface="me")


def test_the_cli_runs_model_exchange_and_refuses_strict_with_it(tmp_path):
    from em_mes.cli import main

    sc = Scenario.load(PAPER).with_(name="me-cli", cycles=1)
    path = tmp_path / "one.json"
    sc.save(path)
    assert main(["run", str(path), "--interface", "me", "--quiet", "--out", str(tmp_path / "run")]) == 0
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    assert info["timing"]["interface"] == "ModelExchange"
    with pytest.raises(SystemExit):
        main(["run", str(path), "--interface", "me", "--strict"])


def test_the_native_master_refuses_model_exchange_options_where_they_do_not_apply(native_master, tmp_path):
    for args, why in ((["campaign", PAPER, "--interface", "me", "--draws", "1"], "Co-Simulation only"),
                      (["run", PAPER, "--rtol", "1e-9", "--cycles", "1"], "needs --interface me")):
        r = run_native(native_master, *args, "--out", tmp_path / "x", check=False)
        assert r.returncode != 0 and why in r.stderr, r.stderr
    with pytest.raises(SystemExit):
        from em_mes.cli import main

        main(["run", str(PAPER), "--rtol", "1e-9"])
