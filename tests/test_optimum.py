"""The true optimum of the integral cost (em_mes.optimum, `reference --gains`): the batch
evaluator against the reference's own run, its refusals, and the cached optima
(data/optima_cost2.json) checked with one short search."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from em_mes import experiment, optimum, paths
from em_mes.learner_bench import Box
from em_mes.scenario import Scenario

ROOT = paths.ROOT
CACHE = ROOT / "data" / "optima_cost2.json"


@pytest.fixture(scope="module")
def cache():
    return json.loads(CACHE.read_text())


@pytest.fixture(scope="module")
def box():
    return Box(paths.controller_fmu())


def one_cycle(c_u: float) -> Scenario:
    return Scenario.load(ROOT / "scenarios" / "paper.json").with_(
        cycles=1, controller={"cost_kind": 2, "C_u": c_u, "learning": False})


def test_the_batch_evaluator_is_the_references_own_cycle(tmp_path, box):
    """The nominal gains through `--gains` give the reference's Q bit for bit; a cycle that
    leaves the model's domain costs inf; a malformed line is refused with its line number."""
    sc = one_cycle(0.1)
    ref = experiment.monolithic(sc, tmp_path / "ref")["cycles"][0]["Q"]
    evaluate = optimum.Evaluator(sc, tmp_path, rtol=1e-11)
    q = evaluate(np.array([box.nominal, [1.0, 2.0, 3.0, 4.0]]))
    assert q[0] == ref and q[1] == np.inf
    r = subprocess.run([str(optimum.reference_binary()), str(evaluate.path), "--gains", "-"], input="1 2 x 4\n",
                       capture_output=True, text=True)
    assert r.returncode != 0 and "-:1" in r.stderr, r.stderr


def test_the_cached_optima_say_what_they_measured(cache, box):
    """Every scenario of the family is there with its evidence, and the flags follow from it."""
    s = cache["scenarios"]
    assert {"paper_regime", "paper"} <= set(s)
    assert sum(v["kind"] == "tuned" for v in s.values()) >= 8 and sum(v["kind"] == "held-out" for v in s.values()) >= 2
    assert cache["command"].startswith("em-mes optimum")
    assert np.allclose(cache["box"]["theta_min"], box.lo) and np.allclose(cache["box"]["theta_max"], box.hi)
    for name, v in s.items():
        assert v["Q1"] is None or v["Q_star"] < v["Q1"], name  # None: the nominal cycle leaves the domain
        assert v["interior"] == (min(v["face_margin"]) >= optimum.INTERIOR), name
        assert v["global"] == (v["seeds_spread"] <= optimum.AGREEMENT), name
        assert len(v["seeds_Q"]) == cache["search"]["seeds"], name


def test_a_short_search_does_not_beat_the_cached_optimum_of_paper_json(cache, box, tmp_path):
    """Q at the cached gains is Q* (re-evaluated at rtol 1e-11), and one short differential
    evolution from a seed the cache did not use finds nothing lower by more than 1e-3."""
    v = cache["scenarios"]["paper"]
    sc = one_cycle(cache["cost"]["C_u"])
    final = optimum.Evaluator(sc, tmp_path, rtol=optimum.FINAL_RTOL)
    assert float(final(np.array(v["gains"]))[0]) == pytest.approx(v["Q_star"], rel=1e-9)
    r = optimum.search(optimum.Evaluator(sc, tmp_path), box, seed=99, popsize=6, maxiter=25)
    q = float(final(box.gains(np.array(r["theta"])))[0])
    assert q >= v["Q_star"] * (1 - optimum.AGREEMENT), (q, v["Q_star"])
