"""Benchmark of the gain learners on the same FMUs and cycle budget (issue 6).

    .venv/bin/python tools/learner_bench.py --draws 5 --cycles 100 --out results/learner_bench

Scenarios: the README's (scenarios/paper.json: dk = +158 N/m, deta = +0.0753 kg/s, bounds twice
that) plus random draws of the model uncertainty (dk = +U(0.05, 0.2) % of k; a weaker spring fails the nominal first cycle, deta =
+-U(0.5, 2) % of eta, bounds twice |d|), at the coarse step h = 1e-4 s.

Learners:
  paper       the paper-exact MES law with its amplitude schedule and the safeguard (learner = 1)
  cycle_es    per-cycle ES in normalised coordinates (learner = 2)
  window_ls   window least squares, orthogonal dithers, trust region (learner = 3)
  cernml_es   cernml-extremum-seeking (PyPI) driving K1_external..k_external each cycle
  gp_minimize scikit-optimize's GP Bayesian optimisation (ask/tell), same driving
The external tuners search the same box of theta = ln(K / K_nominal) as learners 2 and 3 and
see ln(Q/Q(1)); gains they propose that the safeguard refuses are counted and told a penalty.

Figures of merit: cycles to Q <= 0.5 Q(1) and <= 0.1 Q(1), Q/Q(1) after 40 and 100 cycles,
landing velocity error |z2| at the end of the last cycle [mm/s], cycles whose proposed gains
were not admissible (refused by the safeguard: the paper law's and the peers' count); median and
worst case over the draws.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from external_tuner import CycleLoop, admissible  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
NOMINAL = np.array([-500.0, -125.0, -26.0, 1.0])
THETA_LO = np.array([-2.0] * 4)  # the controller's defaults theta_min, theta_max_*
THETA_HI = np.array([6.0, 4.0, 2.0, 11.0])
K0, ETA0 = 1.58e5, 7.53
LEARNERS = ("paper", "cycle_es", "window_ls", "cernml_es", "gp_minimize")


def scenarios(draws: int, seed: int):
    paper = json.loads((ROOT / "scenarios" / "paper.json").read_text())
    out = [("paper", paper["plant"], {k: paper["controller"][k] for k in ("delta_stiffness_max", "delta_damping_max")})]
    rng = random.Random(seed)
    for i in range(1, draws):
        # A weaker true spring (dk < 0) makes the nominal first cycle fail (Discard at t ~ 0.5 s):
        # the draws keep the sign of the paper's dk.
        dk = rng.uniform(0.05e-2, 0.2e-2) * K0
        de = rng.choice((-1, 1)) * rng.uniform(0.5e-2, 2e-2) * ETA0
        out.append((f"draw{i}", {"delta_stiffness": dk, "delta_damping": de},
                    {"delta_stiffness_max": 2 * abs(dk), "delta_damping_max": 2 * abs(de)}))
    return out


def gains(theta):
    return NOMINAL * np.exp(np.asarray(theta))


class Peer:
    """ask/tell over theta with the penalty for refused proposals."""

    def __init__(self, name: str, seed: int):
        self.name = name
        self.ys = []
        if name == "cernml_es":
            from cernml.extremum_seeking import ExtremumSeeker

            # Normalised box u in [-1, 1]^4; oscillation 0.1 of the half-width, the package's
            # default gain; cost ln J (scale-free).
            self.es = ExtremumSeeker(gain=0.2, oscillation_size=0.1, oscillation_sampling=10)
            self.step = None
        else:
            from skopt import Optimizer

            self.opt = Optimizer(list(zip(THETA_LO, THETA_HI)), base_estimator="GP", n_initial_points=5,
                                 acq_func="EI", random_state=seed)

    def _u(self, theta):
        return (np.asarray(theta) - (THETA_LO + THETA_HI) / 2) / ((THETA_HI - THETA_LO) / 2)

    def _theta(self, u):
        return (THETA_LO + THETA_HI) / 2 + np.asarray(u) * (THETA_HI - THETA_LO) / 2

    def tell_ask(self, theta, y):
        self.ys.append(y)
        if self.name == "cernml_es":
            if self.step is None:
                self.step = self.es.calc_next_step(self._u(theta), cost=y, bounds=(-np.ones(4), np.ones(4)))
            else:
                self.step = self.es.calc_next_step(self.step, cost=y)
            return self._theta(self.step.params)
        self.opt.tell([float(x) for x in theta], float(y))
        return np.array(self.opt.ask())


def run(learner: str, plant: dict, bounds: dict, cycles: int, h: float, seed: int) -> dict:
    ctrl = dict(bounds)
    peer = None
    if learner in ("paper", "cycle_es", "window_ls"):
        ctrl.update(learning=True, learner={"paper": 1, "cycle_es": 2, "window_ls": 3}[learner])
    else:
        ctrl.update(learning=False, external_gains=True)
        peer = Peer(learner, seed)
    loop = CycleLoop(plant, ctrl, h, initial_gains=list(NOMINAL) if peer else None)
    qs, z2, refused = [], [], 0
    state = {"theta": np.zeros(4), "q1": None}

    def decide(q, z):
        q1 = state["q1"] = state["q1"] or q
        y = math.log(max(q, 1e-12 * q1) / q1)
        if state.get("refused"):
            y = max(peer.ys) + 1.0  # what a user would tell a tuner for an infeasible point
        theta = np.clip(peer.tell_ask(state["theta"], y), THETA_LO, THETA_HI)
        state["theta"] = theta
        g = gains(theta)
        state["refused"] = not admissible(g)
        return g

    failed = None
    t0 = time.perf_counter()
    try:
        for _ in range(cycles):
            info = loop.run_cycle(decide if peer else None)
            qs.append(info["Q"])
            z2.append(info["z_end"][1] * 1e3)
            if peer and state.get("refused") and len(qs) < cycles:
                refused += 1
        if not peer:
            refused = int(loop.controller.get("rejections"))
    except Exception as e:  # a diverging cycle: the run ends there
        failed = str(e)[:200]
    finally:
        loop.close()
    if not qs:
        return {"learner": learner, "J": [], "Q1": None, "c50": None, "c10": None, "J40": None, "J100": None,
                "v_land": None, "refused": refused, "failed": failed or "no cycle", "seconds": time.perf_counter() - t0}
    q1 = qs[0]
    j = [q / q1 for q in qs]

    def first(th):
        return next((i + 1 for i, x in enumerate(j) if x <= th), None)

    return {
        "learner": learner, "J": j, "Q1": q1, "c50": first(0.5), "c10": first(0.1),
        "J40": j[39] if len(j) >= 40 else None, "J100": j[99] if len(j) >= 100 else None,
        "v_land": abs(z2[-1]) if z2 else None, "refused": refused, "failed": failed,
        "seconds": time.perf_counter() - t0,
    }


def summary(rows, cycles):
    def agg(vals, worst):
        miss = [v for v in vals if v is None]
        vals = [v for v in vals if v is not None]
        if not vals:
            return "never"
        med = statistics.median(vals + [math.inf] * len(miss)) if miss else statistics.median(vals)
        w = math.inf if miss else worst(vals)
        f = (lambda x: "never" if x == math.inf else (f"{x:.3g}" if isinstance(x, float) else str(x)))
        return f"{f(med)} / {f(w)}"

    lines = ["| learner | cycles to 0.5 Q(1) | cycles to 0.1 Q(1) | Q/Q(1) at 40 | Q/Q(1) at 100 | landing |z2| [mm/s] | refused (inadmissible) cycles | failed runs |",
             "|---|---|---|---|---|---|---|---|"]
    for name in LEARNERS:
        r = [x for x in rows if x["learner"] == name]
        if not r:
            continue
        lines.append("| " + " | ".join([
            name, agg([x["c50"] for x in r], max), agg([x["c10"] for x in r], max),
            agg([x["J40"] for x in r], max), agg([x["J100"] for x in r], max) if cycles >= 100 else "-",
            agg([x["v_land"] for x in r], max), agg([x["refused"] for x in r], max),
            str(sum(1 for x in r if x["failed"])),
        ]) + " |")
    return "\n".join(lines) + "\n\nEach cell: median / worst over the scenarios (\"never\": not reached within the budget).\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=int, default=5, help="scenarios: the README's plus draws-1 random ones")
    ap.add_argument("--cycles", type=int, default=100)
    ap.add_argument("--step", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--learners", default=",".join(LEARNERS))
    ap.add_argument("--out", default=str(ROOT / "results" / "learner_bench"))
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for si, (name, plant, bounds) in enumerate(scenarios(a.draws, a.seed)):
        for learner in a.learners.split(","):
            r = run(learner, plant, bounds, a.cycles, a.step, a.seed + si)
            r.update(scenario=name, plant=plant)
            rows.append(r)
            print(f"{name:7s} {learner:12s} c50 {r['c50']} c10 {r['c10']} J40 {r['J40']} refused {r['refused']}"
                  f" failed {bool(r['failed'])} ({r['seconds']:.0f} s)", flush=True)
            (out / "runs.json").write_text(json.dumps(rows, indent=1))
    table = summary(rows, a.cycles)
    (out / "table.md").write_text(f"h = {a.step} s, {a.cycles} cycles, {a.draws} scenarios (seed {a.seed})\n\n" + table)
    print(table)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4))
        for name in a.learners.split(","):
            js = [x["J"] for x in rows if x["learner"] == name and x["J"]]
            if not js:
                continue
            n = min(len(j) for j in js)
            med = np.median(np.array([j[:n] for j in js]), axis=0)
            ax.semilogy(range(1, n + 1), med, label=name)
        ax.axhline(0.1, color="grey", ls=":")
        ax.set_xlabel("cycle")
        ax.set_ylabel("median Q/Q(1) over scenarios")
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "learners.png", dpi=120)
    except ImportError:
        pass


if __name__ == "__main__":
    main()
