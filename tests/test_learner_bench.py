"""The learners through fmpy: the external-gains loop, the peers of em_mes.learner_bench and a short
benchmark that asserts the ordering of the learners it measures (scenarios/paper.json, h = 1e-4 s).

The long benchmark (7 scenarios x 100 cycles, about 10 minutes) is in docs/results.md; this one
runs 8 cycles per learner on paper.json and checks what must hold on any budget: the
project's learner 3 reaches 0.1 Q(1) within 3 cycles, at least 3x sooner than the paper's law,
runs no cycle above twice Q(1), and ends below the untuned cernml seeker; the GP
tuner's refused proposals are the controller's verdicts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from em_mes import campaign
from em_mes import learner_bench as lb
from em_mes.tuner import TunedLoop

H = 1e-4
NOMINAL = [-500.0, -125.0, -26.0, 1.0]


def routh_hurwitz(g) -> bool:
    """s^3 - K3 s^2 - K2 s - K1 Hurwitz and k > 0, written out here independently of the FMU."""
    k1, k2, k3, k = g
    return -k3 > 0 and -k1 > 0 and k3 * k2 > -k1 and k > 0


@pytest.fixture(scope="module")
def scenario():
    name, plant, bounds = lb.scenarios(1)[0]
    assert name == "paper"
    return plant, bounds


@pytest.fixture(scope="module")
def runs(scenario, plant_fmu, controller_fmu):
    plant, bounds = scenario
    fmus = (str(plant_fmu), str(controller_fmu))
    return {name: lb.run(name, plant, bounds, 8, H, 6, fmus)
            for name in ("paper", "window_ls", "cernml_es", "gp_minimize")}


def test_the_draws_are_the_robustness_campaigns(plant_fmu):
    sc = lb.scenarios(4, 1, plant_fmu)
    assert [s[0] for s in sc] == ["paper", "draw0", "draw1", "draw2"]
    ds = campaign.draws(3, 1, 158.0, 0.0753)
    for (_, plant, bounds), d in zip(sc[1:], ds):
        assert plant == {"delta_stiffness": d["delta_stiffness"], "delta_damping": d["delta_damping"]}
        assert bounds == {"delta_stiffness_max": 158.0, "delta_damping_max": 0.0753}


def test_the_box_is_the_controllers(controller_fmu):
    box = lb.Box(str(controller_fmu), {"theta_max_K2": 3.0})
    assert list(box.lo) == [-2.0] * 4
    assert list(box.hi) == [6.0, 3.0, 5.0, 4.0]
    assert list(box.nominal) == NOMINAL
    assert list(box.gains([0.0, 1.0, 0.0, 0.0])) == [-500.0, -125.0 * math.e, -26.0, 1.0]


def test_short_benchmark_orders_the_learners(runs):
    paper, ls, cern, gp = (runs[n] for n in ("paper", "window_ls", "cernml_es", "gp_minimize"))
    for r in runs.values():
        assert r["failed"] is None and len(r["J"]) == 8 and r["J"][0] == 1.0
        assert all(math.isfinite(j) and j >= 0 for j in r["J"])
    # Learner 3: 0.1 Q(1) within 3 cycles (measured 3); the paper law not within 8 (it needs 12).
    assert ls["c10"] is not None and ls["c10"] <= 3, ls["J"]
    assert paper["c10"] is None or paper["c10"] >= 3 * ls["c10"], paper["J"]
    assert ls["J"][-1] < min(paper["J"][-1], cern["J"][-1]), (ls["J"], paper["J"], cern["J"])
    # Safety: no destabilising cycle and no cycle above the cost bound (cost_bound = 2) times
    # Q(1) for the project's learners (their proposals the cost bound refuses run projected);
    # the paper law's printed amplitudes are refused from the first cycle on.
    for r in (ls, paper):
        assert r["applied_bad"] == 0 and r["cost_bound"] == 2.0
        assert r["over_q1"] == 0 and r["worst"] <= 2.0, r["J"]
    assert paper["refused"] > 0
    # The GP tuner is told about every refusal of a proposal that would have run (the verdicts
    # come from the FMU's rejections; a refusal of the last proposal has no next cycle).
    assert gp["applied_bad"] == 0
    assert gp["penalised"] <= gp["refused"] <= gp["penalised"] + 1
    assert gp["refused"] > 0, "this seed's random initial design has proposals the safeguard refuses"


def test_uniform_draws_count_refusals_as_misses(scenario, plant_fmu, controller_fmu):
    plant, bounds = scenario
    r = lb.uniform_hits(plant, bounds, 6, H, 1, (str(plant_fmu), str(controller_fmu)))
    assert r["draws"] == 6 and 0 <= r["refused"] <= 6
    assert 0.0 <= r["p10"] <= r["p50"] <= 1.0 - r["refused"] / 6 + 1e-12


def test_summary_reports_median_and_worst(runs):
    table = lb.summary(list(runs.values()), 8)
    row = next(line for line in table.splitlines() if line.startswith("| window_ls"))
    c10 = runs["window_ls"]["c10"]
    assert f"| {c10} / {c10} |" in row
    # cernml-extremum-seeking does not reach 0.5 Q(1) in 8 cycles: "never" in its first cells.
    assert runs["cernml_es"]["c50"] is None
    assert next(line for line in table.splitlines() if line.startswith("| cernml_es")).startswith(
        "| cernml_es | never | never |")


def test_external_gains_take_effect_in_the_next_cycle(scenario, plant_fmu, controller_fmu):
    """The master's hook sets K*_external at the cycle's last step; the event step applies them
    (or the safeguard refuses them, and the FMU's rejections count says so)."""
    plant, bounds = scenario
    # safeguard_mode 1: a refused proposal leaves the last gains in force (mode 3 would apply a
    # point toward it).
    ctrl = dict(bounds, learning=False, external_gains=True, safeguard_mode=1)
    loop = TunedLoop(plant, ctrl, H, initial_gains=NOMINAL, plant_fmu=str(plant_fmu),
                     controller_fmu=str(controller_fmu))
    try:
        good = [-2000.0, -2000.0, -60.0, 2.0]
        fast = [-500.0, -125.0 * math.exp(4), -26.0 * math.exp(-2), math.exp(11.5)]  # h rho = 3.2
        assert routh_hurwitz(good) and routh_hurwitz(fast)
        plan = iter([good, fast])
        first = loop.run_cycle(lambda q, z: next(plan))
        assert first["gains"] == NOMINAL and first["next_gains"] == good and first["rejections"] == 0
        second = loop.run_cycle(lambda q, z: next(plan))
        assert second["gains"] == good and second["Q"] < 0.5 * first["Q"]
        # Refused by the sampled-data part of the safeguard: the last gains stay.
        assert second["next_gains"] == good and second["rejections"] == 1
        third = loop.run_cycle()
        assert third["gains"] == good and np.isclose(third["Q"], second["Q"], rtol=1e-12)
        assert first["admissible"] and second["admissible"] and third["admissible"]
    finally:
        loop.close()


@pytest.mark.parametrize("name", ["cma_es", "optuna_tpe", "random"])
def test_the_further_peers_propose_inside_the_box_and_reproducibly(name, controller_fmu):
    """CMA-ES (pycma, one candidate per cycle, a generation told once all its candidates ran),
    Optuna's TPE and uniform random search: every proposal inside the box, the same sequence
    from the same seed, CMA-ES moving its mean toward lower costs on a quadratic in theta
    (measured: the cost of its mean 8.5x lower after 120 proposals) and TPE's last proposals
    far cheaper than its random start-up ones (measured over seeds 3-5: the mean cost of the
    last 40 is 36-53x below that of the first 10)."""
    box = lb.Box(controller_fmu)
    target = box.lo + 0.3 * (box.hi - box.lo)
    cost = lambda th: float(np.sum(((th - target) / (box.hi - box.lo)) ** 2))  # noqa: E731

    def proposals(seed):
        peer, theta, out = lb.Peer(name, seed, box), np.zeros(4), []
        for _ in range(120):
            theta = peer.tell_ask(theta, cost(theta))
            out.append(theta)
        return np.array(out), peer

    a, peer = proposals(3)
    b, _ = proposals(3)
    assert np.array_equal(a, b)
    assert np.all(a >= box.lo - 1e-12) and np.all(a <= box.hi + 1e-12)
    if name == "cma_es":
        assert cost(peer.es.mean) < 0.2 * cost(np.zeros(4)), peer.es.mean
    elif name == "optuna_tpe":
        costs = [cost(th) for th in a]
        assert np.mean(costs[-40:]) < 0.1 * np.mean(costs[:10]), costs
        # The nominal cycle was told first: the study holds it and every proposal told since.
        assert len(peer.study.trials) == 121 and peer.study.trials[0].params["theta0"] == 0.0
    else:
        assert len({tuple(x) for x in a}) == len(a)
