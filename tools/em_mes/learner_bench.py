"""Benchmark of the gain learners on the same FMUs and cycle budget.

    em-mes learner-bench --draws 5 --cycles 100 --out results/learner_bench
    em-mes learner-bench --draws 6 --cycles 100 --jobs 2 --out results/learner_bench_draws

Each (scenario, learner) run is a separate process (--jobs of them at a time, each ended after
--timeout s); the FMUs are copied from dist/ once at the start, so a rebuild during the
benchmark does not mix versions (their sha256 are written to runs.json).

Scenarios: scenarios/paper.json (dk = +158 N/m, deta = +0.0753 kg/s, bounds twice
that) plus the robustness campaign's draws of the model uncertainty (tools/campaign_dask.py, the
same as `native-master campaign`: |dk| <= 1e-3 k, |deta| <= 1e-2 eta uniform from seed 1,
bounds = those limits; em_mes.campaign), at the step `em-mes step-study` chooses for learners 1-3, h = 5e-4 s.

Learners:
  paper       the paper-exact MES law with its amplitude schedule and the safeguard (learner = 1)
  cycle_es    per-cycle ES in normalised coordinates (learner = 2)
  window_ls   window least squares, orthogonal dithers, trust region (learner = 3)
  cernml_es   cernml-extremum-seeking (PyPI) driving K1_external..k_external each cycle
  gp_minimize scikit-optimize's GP Bayesian optimisation (ask/tell), same driving
  cma_es      pycma's CMA-ES (ask/tell, one candidate per cycle), same driving
  optuna_tpe  Optuna's TPE sampler (ask/tell, its defaults, the nominal cycle told first), same driving
  random      uniform random search over the box (the floor), same driving
The external tuners search the same box of theta = ln(K / K_nominal) as learners 2 and 3 and
see ln(Q/Q(1)); gains they propose that the controller's safeguard refuses (its verdict is read
from the FMU's `rejections`) are counted and told a penalty.

Figures of merit: cycles to Q <= 0.5 Q(1) and <= 0.1 Q(1), Q/Q(1) after 40 and 100 cycles,
landing velocity error |z2| at the end of the last cycle [mm/s], cycles whose proposed gains
the controller's safeguard refused (Routh-Hurwitz, its sampled-data limit, the envelope or the
cost bound: every learner's and peer's count), the worst single cycle's Q/Q(1) and the cycles
above the cost bound (Q > cost_bound Q(1), and Q > cost_bound min(Q(1), best Q before it), the
controller's cost_bound, default 2); median and worst case over the draws. --cost-kind 2 runs
the integral cost (C_u = 0 unless --controller says otherwise).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import shutil
import tempfile
import math
import statistics
import time
from pathlib import Path

import numpy as np

from . import paths
from .args import Parser, positive_int, positive_float
from .campaign import draws as campaign_draws, nominal
from .scenario import Scenario
from .tuner import TunedLoop

BOX = ("theta_max_K1", "theta_max_K2", "theta_max_K3", "theta_max_k")
NOMINAL_GAINS = ("K1_nominal", "K2_nominal", "K3_nominal", "k_nominal")
LEARNERS = ("paper", "cycle_es", "window_ls", "cernml_es", "gp_minimize", "cma_es", "optuna_tpe", "random")
#: The peers: tuners outside the controller, driving K1_external..k_external each cycle.
PEERS = ("cernml_es", "gp_minimize", "cma_es", "optuna_tpe", "random")


class Box:
    """The normalised coordinates theta = ln(K / K_nominal) and the box the peers search: the
    same as learners 2 and 3, read from the controller FMU (start values of K*_nominal,
    theta_min, theta_max_*, or the overrides in `extra`)."""

    def __init__(self, controller_fmu, extra=None):
        from fmpy import read_model_description

        names = BOX + ("theta_min",) + NOMINAL_GAINS
        start = {v.name: float(v.start) for v in read_model_description(str(controller_fmu)).modelVariables
                 if v.name in names}
        start.update({k: float(v) for k, v in (extra or {}).items() if k in start})
        self.lo = np.array([start["theta_min"]] * 4)
        self.hi = np.array([start[n] for n in BOX])
        self.nominal = np.array([start[n] for n in NOMINAL_GAINS])

    def gains(self, theta) -> np.ndarray:
        return self.nominal * np.exp(np.asarray(theta))

    def u(self, theta) -> np.ndarray:
        """theta scaled to [-1, 1]^4."""
        return (np.asarray(theta) - (self.lo + self.hi) / 2) / ((self.hi - self.lo) / 2)

    def theta(self, u) -> np.ndarray:
        return (self.lo + self.hi) / 2 + np.asarray(u) * (self.hi - self.lo) / 2


def scenarios(draws: int, campaign_seed: int = 1, plant_fmu=None):
    """scenarios/paper.json, then the first draws - 1 draws of the robustness campaign
    (`native-master campaign` / em_mes.campaign with their defaults: the same SplitMix64
    stream from `campaign_seed`, |dk| <= 1e-3 k, |deta| <= 1e-2 eta, the controller's bounds
    delta_*_max set to those bounds)."""
    paper_json = paths.ROOT / "scenarios" / "paper.json"
    paper = json.loads(paper_json.read_text())
    out = [("paper", paper["plant"], {k: paper["controller"][k] for k in ("delta_stiffness_max", "delta_damping_max")})]
    if draws <= 1:
        return out
    base = Scenario.load(paper_json)
    plant_fmu = str(plant_fmu or paths.plant_fmu())
    bk = 1e-3 * nominal(base, "spring_stiffness", plant_fmu)
    beta = 1e-2 * nominal(base, "damping", plant_fmu)
    for d in campaign_draws(draws - 1, campaign_seed, bk, beta):
        out.append((f"draw{d['index']}", {"delta_stiffness": d["delta_stiffness"], "delta_damping": d["delta_damping"]},
                    {"delta_stiffness_max": bk, "delta_damping_max": beta}))
    return out


def tuned_loop(plant: dict, ctrl: dict, h: float, box: Box, fmus=None, external=False) -> TunedLoop:
    """The benchmark's loop on the FMUs `fmus` (plant, controller; default the project's),
    starting from the nominal gains through K*_external when an external tuner drives it."""
    kw = {} if fmus is None else {"plant_fmu": fmus[0], "controller_fmu": fmus[1]}
    return TunedLoop(plant, ctrl, h, initial_gains=list(box.nominal) if external else None, **kw)


class Peer:
    """ask/tell over theta with the penalty for refused proposals."""

    def __init__(self, name: str, seed: int, box: Box):
        self.name, self.box = name, box
        self.ys = []
        if name == "random":
            self.rng = np.random.default_rng(seed)
        elif name == "cma_es":
            import cma

            # From the nominal gains (theta = 0), a step of a sixth of the box's width, its
            # default population; the bounds are the box.
            self.es = cma.CMAEvolutionStrategy(np.zeros(4), float(np.mean(box.hi - box.lo)) / 6.0,
                                               {"bounds": [list(box.lo), list(box.hi)], "seed": seed + 1,
                                                "verbose": -9})
            self.asked, self.told = [], []
        elif name == "optuna_tpe":
            import optuna

            # Optuna's default sampler, TPE (10 start-up trials, then the tree-structured Parzen
            # estimator), seeded; in-memory study, no storage. The cycle run at the nominal gains
            # is told as a finished trial, as the GP is told it: it is the first of the 10, so 9
            # random proposals follow before TPE's.
            optuna.logging.set_verbosity(optuna.logging.WARNING)
            self.optuna = optuna
            self.space = {f"theta{j}": optuna.distributions.FloatDistribution(float(lo), float(hi))
                          for j, (lo, hi) in enumerate(zip(box.lo, box.hi))}
            self.study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
            self.trial = None
        elif name == "cernml_es":
            from cernml.extremum_seeking import ExtremumSeeker

            # Normalised box u in [-1, 1]^4; oscillation 0.1 of the half-width, the package's
            # default gain; cost ln J (scale-free).
            self.es = ExtremumSeeker(gain=0.2, oscillation_size=0.1, oscillation_sampling=10)
            self.step = None
        else:
            from skopt import Optimizer

            self.opt = Optimizer(list(zip(box.lo, box.hi)), base_estimator="GP", n_initial_points=5,
                                 acq_func="EI", random_state=seed)

    def tell_ask(self, theta, y):
        self.ys.append(y)
        if self.name == "random":
            return self.rng.uniform(self.box.lo, self.box.hi)
        if self.name == "cma_es":
            # The cost y belongs to the candidate the cycle ran with; a generation is told once
            # all its candidates have run (the first cycle, the nominal gains, is not one).
            if self.asked and len(self.told) < len(self.asked):
                self.told.append(y)
                if len(self.told) == len(self.asked):
                    self.es.tell(self.asked, self.told)
                    self.asked, self.told = [], []
            if not self.asked:
                self.asked = list(self.es.ask())
            return np.asarray(self.asked[len(self.told)])
        if self.name == "optuna_tpe":
            if self.trial is None:
                self.study.add_trial(self.optuna.trial.create_trial(
                    params={f"theta{j}": float(x) for j, x in enumerate(theta)}, distributions=self.space,
                    value=float(y)))
            else:
                self.study.tell(self.trial, float(y))
            self.trial = self.study.ask(self.space)
            return np.array([self.trial.params[f"theta{j}"] for j in range(4)])
        if self.name == "cernml_es":
            if self.step is None:
                self.step = self.es.calc_next_step(self.box.u(theta), cost=y, bounds=(-np.ones(4), np.ones(4)))
            else:
                self.step = self.es.calc_next_step(self.step, cost=y)
            return self.box.theta(self.step.params)
        self.opt.tell([float(x) for x in theta], float(y))
        return np.array(self.opt.ask())


def run(learner: str, plant: dict, bounds: dict, cycles: int, h: float, seed: int, fmus=None,
        extra=None) -> dict:
    ctrl = dict(bounds)
    if extra:
        ctrl.update(extra)
    box = Box(fmus[1] if fmus else paths.controller_fmu(), extra)
    peer = None
    if learner not in LEARNERS:
        raise ValueError(f"unknown learner {learner!r} (known: {', '.join(LEARNERS)})")
    if learner in ("paper", "cycle_es", "window_ls"):
        ctrl.update(learning=True, learner={"paper": 1, "cycle_es": 2, "window_ls": 3}[learner])
    else:
        ctrl.update(learning=False, external_gains=True)
        peer = Peer(learner, seed, box)
    loop = tuned_loop(plant, ctrl, h, box, fmus, external=peer is not None)
    qs, z2, penalised, applied_bad = [], [], 0, 0
    state = {"theta": np.zeros(4), "q1": None}

    def decide(q, z):
        q1 = state["q1"] = state["q1"] or q
        y = math.log(max(q, 1e-12 * q1) / q1)
        if state.get("refused"):
            y = max(peer.ys) + 1.0  # what a user would tell a tuner for an infeasible point
        theta = np.clip(peer.tell_ask(state["theta"], y), box.lo, box.hi)
        state["theta"] = theta
        return box.gains(theta)

    failed = None
    t0 = time.perf_counter()
    rejections = 0
    try:
        for _ in range(cycles):
            info = loop.run_cycle(decide if peer else None)
            qs.append(info["Q"])
            z2.append(info["z_end"][1] * 1e3)
            applied_bad += not info["admissible"]  # the controller's verdict on the gains this cycle ran with
            # The controller's safeguard (Routh-Hurwitz and the sampled-data limit) decided on
            # the proposal made at this cycle's end: the next decide() tells the tuner.
            state["refused"] = info["rejections"] > rejections
            rejections = info["rejections"]
            if peer and state["refused"] and len(qs) < cycles:
                penalised += 1
    except Exception as e:  # a diverging cycle: the run ends there
        failed = str(e)[:200]
        if "Discard" in failed:  # admissible by Routh-Hurwitz, yet the co-simulated loop diverged
            applied_bad += 1
    finally:
        refused = int(loop.controller.get("rejections"))  # every refusal, as for learners 1-3
        loop.close()
    if not qs:
        return {"learner": learner, "J": [], "Q1": None, "c50": None, "c10": None, "J40": None, "J100": None,
                "v_land": None, "refused": refused, "penalised": penalised, "applied_bad": applied_bad, "failed": failed or "no cycle", "seconds": time.perf_counter() - t0}
    q1 = qs[0]
    j = [q / q1 for q in qs]
    bound = cost_bound(extra, fmus[1] if fmus else None)
    over = over_bound(qs, bound)

    def first(th):
        return next((i + 1 for i, x in enumerate(j) if x <= th), None)

    return {
        "learner": learner, "J": j, "Q1": q1, "c50": first(0.5), "c10": first(0.1),
        "J40": j[39] if len(j) >= 40 else None, "J100": j[99] if len(j) >= 100 else None,
        "v_land": abs(z2[-1]) if z2 else None, "refused": refused, "penalised": penalised, "applied_bad": applied_bad, "failed": failed,
        "worst": max(j), "over_q1": over[0], "over_best": over[1], "cost_bound": bound,
        "seconds": time.perf_counter() - t0,
    }


def cost_bound(extra=None, controller_fmu=None) -> float:
    """The controller's cost_bound: the override in `extra`, else its start value in the FMU."""
    if extra and "cost_bound" in extra:
        return float(extra["cost_bound"])
    from fmpy import read_model_description

    md = read_model_description(str(controller_fmu or paths.controller_fmu()))
    return next(float(v.start) for v in md.modelVariables if v.name == "cost_bound")


def over_bound(qs, bound: float):
    """Cycles (after the first) with Q > bound Q(1), and with Q > bound min(Q(1), best Q before
    it): the safeguard's cost bound in measured terms (0 when the bound is off)."""
    if not bound:
        return 0, 0
    over_q1 = sum(1 for q in qs[1:] if q > bound * qs[0])
    over_best = sum(1 for i in range(1, len(qs)) if qs[i] > bound * min(qs[:i]))
    return over_q1, over_best


def uniform_hits(plant: dict, bounds: dict, n: int, h: float, seed: int, fmus=None, extra=None) -> dict:
    """How lucky is a random initial design? n cycles, each at gains drawn uniformly in the box
    (through the controller's safeguard: a refused draw runs the last gains and counts as a
    miss); the fractions of draws with Q <= 0.5 Q(1) and <= 0.1 Q(1), Q(1) at the nominal gains."""
    ctrl = dict(bounds)
    ctrl.update(extra or {})
    ctrl.update(learning=False, external_gains=True)
    box = Box(fmus[1] if fmus else paths.controller_fmu(), extra)
    rng = np.random.default_rng(seed)
    draws = [rng.uniform(box.lo, box.hi) for _ in range(n)]
    loop = tuned_loop(plant, ctrl, h, box, fmus, external=True)
    plan = iter(draws)
    infos, failed = [], None
    try:
        for _ in range(n + 1):
            infos.append(loop.run_cycle(lambda q, z: box.gains(next(plan, np.zeros(4)))))
    except Exception as e:  # a draw that diverged (cannot pass the safeguard, but say so if it does)
        failed = str(e)[:200]
    finally:
        loop.close()
    if not infos:
        raise RuntimeError(f"the nominal first cycle failed: {failed}")
    q1 = infos[0]["Q"]
    n = len(infos) - 1  # draws that ran to the end of their cycle
    if failed:
        print(f"  draw {n + 1} ended the loop: {failed}", flush=True)
    # Draw c is proposed at the end of cycle c (0-based) and runs in cycle c + 1 unless refused.
    refused = [infos[c]["rejections"] > (infos[c - 1]["rejections"] if c else 0) for c in range(n)]
    j = [None if refused[c] else infos[c + 1]["Q"] / q1 for c in range(n)]
    total = n + (1 if failed else 0)  # the diverging draw is a miss
    return {"draws": total, "refused": sum(refused), "diverged": int(bool(failed)),
            "p50": sum(1 for x in j if x is not None and x <= 0.5) / total,
            "p10": sum(1 for x in j if x is not None and x <= 0.1) / total}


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

    lines = ["| learner | cycles to 0.5 Q(1) | cycles to 0.1 Q(1) | Q/Q(1) at 40 | Q/Q(1) at 100 | landing \\|z2\\| [mm/s] | refused proposals | cycles run with destabilising gains | failed runs | worst cycle Q/Q(1) | cycles > bound Q(1) | cycles > bound min(Q(1), best before) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in LEARNERS:
        r = [x for x in rows if x["learner"] == name]
        if not r:
            continue
        lines.append("| " + " | ".join([
            name, agg([x["c50"] for x in r], max), agg([x["c10"] for x in r], max),
            agg([x["J40"] for x in r], max), agg([x["J100"] for x in r], max) if cycles >= 100 else "-",
            agg([x["v_land"] for x in r], max), agg([x["refused"] for x in r], max),
            agg([x.get("applied_bad") for x in r], max), str(sum(1 for x in r if x["failed"])),
            agg([x.get("worst") for x in r], max), agg([x.get("over_q1") for x in r], max),
            agg([x.get("over_best") for x in r], max),
        ]) + " |")
    return "\n".join(lines) + (
        "\n\nEach cell: median / worst over the scenarios (\"never\": not reached within the budget; a run"
        " that stopped early counts as never). Cycles counted from 1. \"refused proposals\": cycles whose"
        " proposed gains the controller's safeguard refused (Routh-Hurwitz, the fastest error pole times h"
        " above sampled_margin, the envelope or the cost bound: the controller's `rejections` count, for every"
        " learner; what runs instead is mode 3's point toward the proposal); \"cycles run with"
        " destabilising gains\": cycles whose applied gains failed Routh-Hurwitz, plus the cycle in which"
        " gains that pass it made the co-simulated loop diverge (the plant's air gap closed, fmi2Discard);"
        " that ends the run (\"failed runs\"), and its landing |z2| is the last completed cycle's."
        " \"worst cycle\": the largest Q/Q(1) of the run; \"cycles > bound ...\": cycles after the first whose Q"
        " exceeds the controller's cost_bound times Q(1), and times the least Q of the cycles before it"
        " (what the safeguard's predicted-cost check aims at).\n")


def main(argv=None):
    ap = Parser(prog="em-mes learner-bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--draws", type=positive_int, default=5, help="scenarios: paper.json plus draws-1 random ones")
    ap.add_argument("--cycles", type=positive_int, default=100)
    ap.add_argument("--step", type=positive_float, default=5e-4, help="communication step [s] (em-mes step-study)")
    ap.add_argument("--seed", type=int, default=6, help="scenario i's random tuners get seed + i")
    ap.add_argument("--campaign-seed", type=int, default=1, help="seed of the robustness campaign's draws")
    ap.add_argument("--peer-seed", type=int, default=0,
                    help="added to the peers' random seeds only (same scenarios, other runs of the random tuners)")
    ap.add_argument("--learners", default=",".join(LEARNERS))
    ap.add_argument("--out", default=str(paths.results_dir() / "learner_bench"))
    ap.add_argument("--jobs", type=positive_int, default=1, help="runs in parallel (one process each)")
    ap.add_argument("--timeout", type=positive_float, default=1800.0, help="seconds before a run is ended")
    ap.add_argument("--controller", default="", help="JSON of extra controller parameters for every run")
    ap.add_argument("--cost-kind", type=int, choices=(1, 2), default=None,
                    help="the controller's cost_kind for every run (1 terminal, 2 integral; default the FMU's, 1)")
    ap.add_argument("--from-json", default="", help="only rebuild table.md and the figure from this runs.json")
    ap.add_argument("--figure-copy", default="", help="also copy the figure there (e.g. docs/learners.png)")
    ap.add_argument("--uniform", type=int, default=0, metavar="N",
                    help="instead of the benchmark: per scenario, the fraction of N gains drawn uniformly in the"
                         " box that reach 0.5 Q(1) and 0.1 Q(1) (what a random initial design can count on)")
    a = ap.parse_args(argv)
    if a.cost_kind is not None:
        ctrl = json.loads(a.controller) if a.controller else {}
        ctrl["cost_kind"] = a.cost_kind
        a.controller = json.dumps(ctrl)
    if a.uniform:
        extra = json.loads(a.controller) if a.controller else None
        print("| scenario | draws | refused by the safeguard | P(Q <= 0.5 Q(1)) | P(Q <= 0.1 Q(1)) |\n|---|---|---|---|---|")
        for si, (name, plant, bounds) in enumerate(scenarios(a.draws, a.campaign_seed)):
            r = uniform_hits(plant, bounds, a.uniform, a.step, a.seed + si + a.peer_seed, extra=extra)
            print(f"| {name} | {r['draws']} | {r['refused']} | {r['p50']:.2f} | {r['p10']:.2f} |", flush=True)
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.from_json:
        d = json.loads(Path(a.from_json).read_text())
        for k_, v_ in d["args"].items():
            if k_ not in ("from_json", "out", "figure_copy"):
                setattr(a, k_, v_)
        rows, wall = d["runs"], d.get("wall", float("nan"))
        for r in rows:  # runs recorded before diverging cycles were counted
            if r.get("failed") and "Discard" in r["failed"] and not r.get("bad_counted"):
                r["applied_bad"] = (r.get("applied_bad") or 0) + 1
                r["bad_counted"] = True
        learners = a.learners.split(",")
        report(a, out, rows, wall, learners)
        return
    snap = Path(tempfile.mkdtemp(prefix="learner_bench_"))
    fmus = []
    for src in (paths.plant_fmu(), paths.controller_fmu()):
        shutil.copy2(src, snap / src.name)
        fmus.append(str(snap / src.name))
    sha = {Path(f).name: hashlib.sha256(Path(f).read_bytes()).hexdigest() for f in fmus}
    extra = json.loads(a.controller) if a.controller else None
    learners = a.learners.split(",")
    tasks = [(si, name, plant, bounds, learner)
             for si, (name, plant, bounds) in enumerate(scenarios(a.draws, a.campaign_seed)) for learner in learners]
    rows = [None] * len(tasks)
    ctx = mp.get_context("fork")

    def child(conn, si, plant, bounds, learner):
        try:
            conn.send(run(learner, plant, bounds, a.cycles, a.step, a.seed + si + a.peer_seed, fmus, extra))
        except BaseException as e:  # noqa: BLE001
            conn.send({"learner": learner, "J": [], "failed": f"{type(e).__name__}: {e}"[:200]})
        conn.close()

    def save():
        done = [r for r in rows if r is not None]
        (out / "runs.json").write_text(json.dumps({"args": vars(a), "fmu_sha256": sha, "runs": done}, indent=1))

    # the GP runs are the slowest (their fit grows with the cycles): start them first
    pending = sorted(range(len(tasks)), key=lambda i: (tasks[i][4] != "gp_minimize", i))
    running, t_all = {}, time.perf_counter()
    while pending or running:
        while pending and len(running) < max(1, a.jobs):
            i = pending.pop(0)
            si, name, plant, bounds, learner = tasks[i]
            rx, tx = ctx.Pipe(duplex=False)
            pr = ctx.Process(target=child, args=(tx, si, plant, bounds, learner), daemon=True)
            pr.start()
            tx.close()
            running[i] = (pr, rx, time.perf_counter())
        mp.connection.wait([rx for _, rx, _ in running.values()], timeout=1.0)
        for i, (pr, rx, t0) in list(running.items()):
            si, name, plant, bounds, learner = tasks[i]
            r = None
            if rx.poll():
                try:
                    r = rx.recv()
                except EOFError:
                    r = {"learner": learner, "J": [], "failed": f"worker died (exit {pr.exitcode})"}
            elif time.perf_counter() - t0 > a.timeout:
                pr.terminate()
                r = {"learner": learner, "J": [], "failed": f"timeout after {a.timeout:.0f} s"}
            if r is None:
                continue
            pr.join(5)
            rx.close()
            del running[i]
            for key in ("c50", "c10", "J40", "J100", "v_land", "Q1", "applied_bad"):
                r.setdefault(key, None)
            r.setdefault("refused", None)
            r.setdefault("seconds", time.perf_counter() - t0)
            r.update(scenario=name, plant=plant, bounds=bounds, bad_counted=True)
            rows[i] = r
            print(f"{name:7s} {learner:12s} c50 {r['c50']} c10 {r['c10']} J40 {r['J40']} refused {r['refused']}"
                  f" bad {r['applied_bad']} failed {r['failed']} ({r['seconds']:.0f} s)", flush=True)
            save()
    shutil.rmtree(snap, ignore_errors=True)
    wall = time.perf_counter() - t_all
    rows = [r for r in rows if r is not None]
    (out / "runs.json").write_text(json.dumps({"args": vars(a), "fmu_sha256": sha, "wall": wall, "runs": rows}, indent=1))
    report(a, out, rows, wall, learners)


def report(a, out, rows, wall, learners):
    table = summary(rows, a.cycles)
    (out / "table.md").write_text(
        f"h = {a.step} s, {a.cycles} cycles, {a.draws} scenarios (paper.json and the campaign's draws, seed"
        f" {getattr(a, 'campaign_seed', 1)}; tuner seeds {a.seed} + i + {getattr(a, 'peer_seed', 0)}), {a.jobs} jobs, wall {wall:.0f} s"
        + (f", controller overrides {a.controller}" if a.controller else "") + "\n\n" + table)
    print(table)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        names = [n for n in learners if any(x["J"] for x in rows if x["learner"] == n)]
        fig, axes = plt.subplots(1, len(names), figsize=(3.0 * len(names), 3.4), sharey=True, squeeze=False)

        def curves(name):
            js = [x["J"] for x in rows if x["learner"] == name and x["J"]]
            m = np.full((len(js), a.cycles), np.nan)
            for r_, j in enumerate(js):
                m[r_, :len(j)] = j
            return m

        ref = np.nanmedian(curves("paper"), axis=0) if "paper" in names else None
        for ax, name in zip(axes[0], names):
            m = curves(name)
            c = np.arange(1, a.cycles + 1)
            med, worst = np.nanmedian(m, axis=0), np.nanmax(m, axis=0)
            if ref is not None and name != "paper":
                ax.semilogy(c, ref, color="grey", lw=0.8, label="paper law (median)")
            ax.fill_between(c, med, worst, color="C0", alpha=0.25, label="median to worst")
            ax.semilogy(c, med, color="C0", label="median")
            ax.axhline(0.1, color="k", ls=":", lw=0.8)
            ax.axhline(0.5, color="k", ls=":", lw=0.5)
            early = sum(1 for x in rows if x["learner"] == name and x.get("failed"))
            ax.set_title(name + (f" ({early} ended early)" if early else ""), fontsize=10)
            ax.set_xlabel("cycle")
        axes[0][0].set_ylabel(f"Q/Q(1) over {a.draws} scenarios")
        axes[0][-1].legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        fig.savefig(out / "learners.png", dpi=120)
        if a.figure_copy:
            shutil.copy2(out / "learners.png", a.figure_copy)
    except ImportError:
        pass


if __name__ == "__main__":
    main()
