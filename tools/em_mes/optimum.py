"""The true optimum of the learning problem on the integral cost (eq. `cost_function2`): a global
search over the learners' box on the monolithic continuous-time reference, per scenario.

    em-mes optimum --c-u 0.1 --seeds 3 --out data/optima_cost2.json

The gains are searched in the learners' coordinates theta = ln(K / K_nominal) over their box
(theta_min .. theta_max_*, read from the controller FMU; em_mes.learner_bench.Box), the cost of
one learning-free cycle computed by the Rust reference (`reference SCENARIO --gains -`: DOP853
over the closed loop, no FMI; a cycle that leaves the model's domain, or gains without a
Lyapunov matrix, cost inf). The search is scipy's differential_evolution (a population per
generation evaluated in one batch), polished by L-BFGS-B, from several seeds; the optimum is
then re-evaluated at the reference's rtol 1e-11. For each scenario the file gives Q*, its gains
and theta, each coordinate's distance from the box faces as a fraction of its log-range
(interior: at least 0.1 from both), and the seeds' agreement (global: the seeds' Q* within 1e-3
relative of each other).

Scenarios: the paper's regime (scenarios/paper_regime.json), scenarios/paper.json, the first
draws of the robustness campaign (seed 1: the draws every learner was tuned on) and draws from
a seed no learner was tuned on (HELD_OUT_SEED), reported apart.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from . import paths
from .args import Parser, positive_int
from .learner_bench import Box, scenarios
from .scenario import Scenario

#: A campaign seed no learner, peer or default was ever tuned on: the held-out draws.
HELD_OUT_SEED = 20261221
#: The reference's tolerance during the search and at the reported optimum.
SEARCH_RTOL, FINAL_RTOL = 1e-8, 1e-11
#: Interior: every coordinate at least this fraction of its log-range from both faces.
INTERIOR = 0.1
#: Global: the seeds' Q* agree to this relative difference.
AGREEMENT = 1e-3


def reference_binary() -> Path:
    from .experiment import reference_binary as find

    return find()


class Evaluator:
    """Q of one learning-free cycle of `scenario` (cost_kind 2) for gain vectors, in batches."""

    def __init__(self, scenario: Scenario, workdir: Path, rtol: float = SEARCH_RTOL):
        self.path = workdir / f"{scenario.name}.json"
        scenario.save(self.path)
        self.exe, self.rtol, self.calls = str(reference_binary()), rtol, 0

    def __call__(self, gains: np.ndarray) -> np.ndarray:
        gains = np.atleast_2d(gains)
        text = "\n".join(" ".join(repr(float(x)) for x in row) for row in gains) + "\n"
        out = subprocess.run([self.exe, str(self.path), "--gains", "-", "--rtol", repr(self.rtol)], input=text,
                             capture_output=True, text=True, check=True).stdout.split()
        self.calls += len(out)
        return np.array([float(x) for x in out])


def search(evaluate: Evaluator, box: Box, seed: int, popsize: int = 15, maxiter: int = 200) -> dict:
    """One global search from `seed`: differential evolution, then L-BFGS-B from its best."""
    from scipy.optimize import differential_evolution, minimize

    bounds = list(zip(box.lo, box.hi))
    r = differential_evolution(lambda th: evaluate(box.gains(th.T)), bounds, vectorized=True, seed=seed,
                               popsize=popsize, maxiter=maxiter, tol=1e-10, polish=False, updating="deferred")
    p = minimize(lambda th: float(evaluate(box.gains(th))[0]), r.x, method="L-BFGS-B", bounds=bounds)
    x = p.x if p.fun <= r.fun else r.x
    return {"seed": seed, "theta": [float(v) for v in x], "Q_search": float(min(p.fun, r.fun)),
            "generations": int(r.nit)}


def optimum(scenario: Scenario, box: Box, seeds, workdir: Path, popsize: int = 15, maxiter: int = 200) -> dict:
    """Q* of `scenario` from each seed, the best re-evaluated at FINAL_RTOL, with the evidence."""
    t0 = time.perf_counter()
    evaluate = Evaluator(scenario, workdir)
    runs = [search(evaluate, box, s, popsize, maxiter) for s in seeds]
    final = Evaluator(scenario, workdir, FINAL_RTOL)
    for r in runs:
        r["Q"] = float(final(box.gains(np.array(r["theta"])))[0])
    best = min(runs, key=lambda r: r["Q"])
    theta = np.array(best["theta"])
    frac = (theta - box.lo) / (box.hi - box.lo)
    margin = np.minimum(frac, 1 - frac)
    qs = [r["Q"] for r in runs]
    q1 = float(final(box.nominal)[0])
    return {
        # Q1 None: the nominal gains' cycle leaves the model's domain (the gap closes).
        "Q_star": best["Q"], "Q1": q1 if np.isfinite(q1) else None, "gains": [float(g) for g in box.gains(theta)], "theta": best["theta"],
        "face_margin": [float(m) for m in margin], "interior": bool(np.all(margin >= INTERIOR)),
        "seeds_Q": qs, "seeds_spread": float((max(qs) - min(qs)) / min(qs)),
        "global": bool((max(qs) - min(qs)) / min(qs) <= AGREEMENT), "evaluations": evaluate.calls + final.calls,
        "seconds": time.perf_counter() - t0, "runs": runs,
    }


def family(draws: int, held_out: int) -> list[tuple[str, str, Scenario]]:
    """(name, kind, scenario): the paper's regime, paper.json and its campaign draws (kind
    "tuned"), and `held_out` draws of HELD_OUT_SEED (kind "held-out"), one cycle each."""
    out = [("paper_regime", "tuned", Scenario.load(paths.ROOT / "scenarios" / "paper_regime.json"))]
    paper = Scenario.load(paths.ROOT / "scenarios" / "paper.json")
    for seed, n, kind in ((1, draws + 1, "tuned"), (HELD_OUT_SEED, held_out + 1, "held-out")):
        for name, plant, bounds in scenarios(n, campaign_seed=seed):
            if name == "paper" and kind == "held-out":
                continue
            label = name if kind == "tuned" else f"held-out-{name}"
            out.append((label, kind, paper.with_(name=label, plant=plant, controller=bounds)))
    return out


def main(argv=None) -> int:
    ap = Parser(prog="em-mes optimum", description=__doc__.split("\n\n")[0])
    ap.add_argument("--c-u", type=float, default=0.1, help="the weight of u^2 in the integral cost [1/V^2]")
    ap.add_argument("--draws", type=int, default=6, help="campaign draws (seed 1) besides paper.json")
    ap.add_argument("--held-out", type=int, default=2, help=f"draws of the held-out seed {HELD_OUT_SEED}")
    ap.add_argument("--seeds", type=positive_int, default=3, help="searches per scenario (seeds 1..N)")
    ap.add_argument("--popsize", type=positive_int, default=15)
    ap.add_argument("--maxiter", type=positive_int, default=200)
    ap.add_argument("--only", default=None, help="comma-separated scenario names (default: all)")
    ap.add_argument("--out", default=None, help="the JSON file (default ./optima.json)")
    args = ap.parse_args(argv)
    if args.c_u < 0:
        ap.error("--c-u must be at least 0")
    box = Box(paths.controller_fmu())
    import tempfile

    work = Path(tempfile.mkdtemp(prefix="em_mes_optimum_"))  # the scenario files the reference reads
    cases = family(args.draws, args.held_out)
    if args.only:
        keep = set(args.only.split(","))
        cases = [c for c in cases if c[0] in keep]
    results = {}
    for name, kind, sc in cases:
        sc = sc.with_(cycles=1, controller={"cost_kind": 2, "C_u": args.c_u, "learning": False})
        r = optimum(sc, box, range(1, args.seeds + 1), work, args.popsize, args.maxiter)
        r.update({"kind": kind, "plant": dict(sc.plant)})
        results[name] = r
        print(f"{name} ({kind}): Q* = {r['Q_star']:.6g} (Q(1) {r['Q1']:.6g}), theta {np.round(r['theta'], 3).tolist()}, "
              f"face margins {np.round(r['face_margin'], 3).tolist()} -> {'interior' if r['interior'] else 'ON A FACE'}, "
              f"seeds within {r['seeds_spread']:.1e} -> {'global' if r['global'] else 'NOT AGREED'}, "
              f"{r['evaluations']} cycles in {r['seconds']:.0f} s", flush=True)
    data = {
        "cost": {"cost_kind": 2, "C_u": args.c_u},
        "box": {"theta_min": box.lo.tolist(), "theta_max": box.hi.tolist(), "nominal": box.nominal.tolist()},
        "search": {"method": "scipy differential_evolution + L-BFGS-B", "popsize": args.popsize,
                   "maxiter": args.maxiter, "seeds": args.seeds, "search_rtol": SEARCH_RTOL,
                   "final_rtol": FINAL_RTOL},
        "command": "em-mes optimum " + " ".join(argv if argv is not None else sys.argv[1:]),
        "scenarios": results,
    }
    out = Path(args.out or "optima.json")
    out.write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
