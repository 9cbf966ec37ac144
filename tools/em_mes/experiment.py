"""The paper's experiment end to end: the project's main job.

    em-mes experiment [SCENARIO.json] [--large LARGE.json] [--engines] [--out DIR] [--cycles N]

runs SCENARIO (default: the checkout's scenarios/paper_regime.json) and writes to --out (default
./experiment-<scenario name> in the directory the command runs in). The main job
(tools/run-main.sh) is

    em-mes experiment scenarios/paper_regime.json --large scenarios/paper.json --engines --out results

It leads with the paper's regime (paper_regime.json: an uncertainty small enough that Q(1) < 2,
so that the amplitude schedule tunes down as the paper's text says), then the paper-exact run of
the same scenario (safeguard off) and what happens, then paper.json, the large-uncertainty case
where the paper's law struggles, with the project's learners next to it. Without --large there
is no large case; without --engines no engines; the paper-exact run and the paper's claims only
for a scenario that runs the paper's law (learner 1):

1. Convergence study: one passive cycle of the lead scenario through the fmpy master at several
   communication steps against the monolithic continuous-time reference (Rust, no FMI);
   the scenario's step must pass it (Q within 0.1 %, x, v, i, u within 0.5 % of their range).
2. The passive controller (learning off) and the learning controller (the scenario's learner)
   on it; the paper-exact run (safeguard off); with --large the large case with learners 1, 2, 3.
3. Figures (PNG), summary.md / summary.json with the paper's claims next to what was measured.
4. With --engines, the co-simulation engines (libcosim, Ecos, fmpy's simulate_ssp;
   em_mes.engines): the loop's SSP of the large case (else of the scenario) in each, one passive
   cycle per step against the same reference, the step of the engines' SSP chosen from that
   table (`<name>.ssp`), and the learning controller for its cycles in libcosim and Ecos from
   that file (engines.png, engines/).
"""

from __future__ import annotations

import json
import math
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from . import master, paths
from .args import Parser, positive_int, step_list
from .scenario import Scenario

STUDY_STEPS = (1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5)
#: The engines' convergence table (fmpy's simulate_ssp, pure Python, at three steps and for
#: three cycles: it does not pass the initial values, the first two cycles show it).
ENGINE_STEPS = (5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5)
FMPY_SSP_STEPS, FMPY_SSP_CYCLES = (2e-4, 1e-4, 5e-5), 3
SIGNALS = ("x", "v", "i", "u")
Q_TOLERANCE = 1e-3
SIGNAL_TOLERANCE = 5e-3
#: The engines' SSP takes the largest step at which libcosim and Ecos meet the project's
#: criteria (the convergence study's): every signal within ENGINE_SIGNAL_TOLERANCE of its
#: range, Q within ENGINE_Q_TOLERANCE of the reference.
ENGINE_SIGNAL_TOLERANCE, ENGINE_Q_TOLERANCE = SIGNAL_TOLERANCE, Q_TOLERANCE


def reference_binary() -> Path:
    """The monolithic reference (`reference`, Rust): EM_MES_REFERENCE, else the checkout's
    target/release/reference (built if missing)."""
    import os

    if os.environ.get("EM_MES_REFERENCE"):
        return Path(os.environ["EM_MES_REFERENCE"])
    if paths.ROOT is None:
        raise FileNotFoundError("the experiment needs the Rust reference binary: set EM_MES_REFERENCE")
    exe = paths.ROOT / "target" / "release" / "reference"
    if not exe.exists():
        subprocess.run(["cargo", "build", "--release", "-q", "-p", "tools", "--bin", "reference"], cwd=paths.ROOT,
                       check=True)
    return exe


def monolithic(scenario: Scenario, out: Path, output_dt: float | None = None) -> dict:
    """Run the Rust monolithic reference on a scenario; returns cycles (and trace)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scenario.json"
    scenario.save(path)
    cmd = [str(reference_binary()), str(path), str(out)]
    if output_dt:
        cmd += ["--output-dt", repr(output_dt)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    res = {"cycles": master.read_cycles(out / "cycles.csv")}
    if output_dt:
        res["trace"] = master.read_trace(out / "trace.csv")
    return res


def deviation(trace: dict, ref: dict) -> dict:
    """Max |co-sim − reference| per signal, relative to the signal's range over the cycle."""
    t_ref = np.asarray(ref["t"])
    out = {}
    for s in SIGNALS:
        r = np.asarray(ref[s])
        c = np.interp(t_ref, np.asarray(trace["t"]), np.asarray(trace[s]))
        mask = (t_ref >= trace["t"][0]) & (t_ref <= trace["t"][-1])
        out[s] = float(np.max(np.abs(c[mask] - r[mask])) / (r.max() - r.min()))
    return out


#: The Model Exchange loop's criteria against the reference: Q and every signal within 1e-6.
ME_TOLERANCE = 1e-6


def convergence_study(scenario: Scenario, out: Path, progress: bool) -> dict:
    passive = scenario.with_(cycles=1, controller={"learning": False}, record_cycles=[])
    ref = monolithic(passive, out / "reference", output_dt=1e-3)
    q_ref = ref["cycles"][0]["Q"]  # the reference's cycles.csv, read as dicts
    rows = []
    steps = sorted(set(STUDY_STEPS) | {scenario.step_size}, reverse=True)
    for h in steps:
        sc = passive.with_(step_size=h, record_every=max(1, round(1e-3 / h)))
        res = master.run(sc, progress=False)
        q = res.cycles[0].Q
        dev = deviation(res.trace, ref["trace"])
        rows.append({
            "h": h, "Q": q, "Q_rel_error": abs(q - q_ref) / q_ref, **{f"dev_{s}": dev[s] for s in SIGNALS},
            "us_per_macro_step": res.timing["us_per_macro_step"],
            "passes": abs(q - q_ref) / q_ref <= Q_TOLERANCE and max(dev.values()) <= SIGNAL_TOLERANCE,
        })
        if progress:
            print(f"  h = {h:g} s: Q = {q:.6g} (reference {q_ref:.6g}, rel. error {rows[-1]['Q_rel_error']:.1e}), "
                  f"max deviation {max(dev.values()):.2e} of range")
    # The same cycle with both FMUs as Model Exchange: no communication step, the accuracy is
    # the solver's (scipy DOP853 at the reference's rtol; the trace sampled every millisecond).
    sc = passive.with_(record_every=max(1, round(1e-3 / passive.step_size)))
    res = master.run(sc, progress=False, interface="me")
    q = res.cycles[0].Q
    dev = deviation(res.trace, ref["trace"])
    me = {"Q": q, "Q_rel_error": abs(q - q_ref) / q_ref, **{f"dev_{s}": dev[s] for s in SIGNALS},
          "seconds_per_cycle": res.timing["seconds_per_cycle"], "stats": res.timing["stats"],
          "rtol": res.timing["solver"]["rtol"],
          "passes": abs(q - q_ref) / q_ref <= ME_TOLERANCE and max(dev.values()) <= ME_TOLERANCE}
    if progress:
        print(f"  Model Exchange (scipy DOP853, rtol {me['rtol']:g}): Q = {q:.9g}, rel. error {me['Q_rel_error']:.1e}, "
              f"max deviation {max(dev.values()):.2e} of range, {me['seconds_per_cycle']:.2f} s per cycle")
    return {"Q_reference": q_ref, "rows": rows, "model_exchange": me}


def engine_study(scenario: Scenario, out: Path, progress: bool, steps=ENGINE_STEPS) -> dict:
    """The engines' convergence table on one passive cycle at `steps` (fmpy's simulate_ssp at
    those of them in FMPY_SSP_STEPS), the step chosen from it, the engines' SSP of the scenario
    at that step, and the learning runs in libcosim and Ecos."""
    from . import engines, ssp

    passive = scenario.with_(cycles=1, controller={"learning": False}, record_cycles=[])
    ref = monolithic(passive, out / "reference", output_dt=1e-3)
    q_ref = ref["cycles"][0]["Q"]
    cycle_time = float(scenario.controller.get("cycle_time", 1.0))
    work = out / "engines"
    probe = ssp.write_ssp(work / "passive.ssp", passive)
    rows = []
    fmpy_steps = tuple(h for h in FMPY_SSP_STEPS if h in steps)
    for engine, hs, cycles in (("libcosim", steps, 1), ("ecos", steps, 1), ("fmpy", fmpy_steps, FMPY_SSP_CYCLES)):
        for h in hs:
            try:
                r = engines.run(engine, probe, cycles, h, record_every=max(1, round(1e-3 / h)))
            except engines.EngineFailure as e:
                rows.append({"engine": engine, "h": h, "cycle": 1, "failed": str(e)})
                continue
            for c in sorted({1, cycles}):
                dev = deviation(trace_of_cycle(r.trace, c, cycle_time), ref["trace"])
                q = r.cycles[c - 1].Q
                rows.append({"engine": engine, "h": h, "cycle": c, "Q": q, "Q_rel_error": (q - q_ref) / q_ref,
                             **{f"dev_{s}": dev[s] for s in SIGNALS},
                             "us_per_macro_step": r.timing["us_per_macro_step"]})
            if progress:
                row = rows[-1] if cycles == 1 else rows[-2]
                print(f"  {engine} h = {h:g} s: max deviation {max(row[f'dev_{s}'] for s in SIGNALS):.2e} of range, "
                      f"Q rel. error {row['Q_rel_error']:+.1e}, {r.timing['us_per_macro_step']:.1f} µs per step")

    def passes(row):
        return ("failed" not in row and max(row[f"dev_{s}"] for s in SIGNALS) <= ENGINE_SIGNAL_TOLERANCE
                and abs(row["Q_rel_error"]) <= ENGINE_Q_TOLERANCE)

    ok = [h for h in steps
          if all(passes(r) for r in rows if r["h"] == h and r["engine"] in ("libcosim", "ecos"))]
    if not ok:
        raise ValueError(f"no step of {steps} passes in libcosim and Ecos")
    h = max(ok)
    path = ssp.write_ssp(out / f"{scenario.name}.ssp", scenario.with_(controller={"learning": True}), step_size=h)
    learning = {}
    for engine in ("libcosim", "ecos"):
        if progress:
            print(f"  {engine}: {scenario.cycles} learning cycles from {path.name} at h = {h:g} s")
        r = engines.run(engine, path, scenario.cycles, h, progress=progress)
        master.write(r, work / engine)
        learning[engine] = r
    return {"Q_reference": q_ref, "rows": rows, "step_size": h, "ssp": path.name, "learning": learning}


def engines_figure(study: dict, runs: dict, scenario: Scenario, out: Path) -> str:
    """Q per cycle: the fmpy master (output derivatives forwarded) next to libcosim and Ecos
    (Jacobi, u held) on the engines' SSP."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, dx) = plt.subplots(2, 1, figsize=(7, 6), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    q = np.asarray(runs["learning"].q())
    n = np.arange(1, len(q) + 1)
    ax.semilogy(n, q, "o-", ms=4, label=f"fmpy master, derivatives, h = {scenario.step_size:g} s")
    for engine, style in (("libcosim", "s--"), ("ecos", "x:")):
        qe = np.asarray(study["learning"][engine].q())
        label = f"{engine} ({study['ssp']}), Jacobi held, h = {study['step_size']:g} s"
        ax.semilogy(n[: len(qe)], qe, style, ms=5, label=label)
        m = min(len(qe), len(q))
        dx.semilogy(n[:m], np.abs(qe[:m] - q[:m]) / q[:m], style, ms=4, label=engine)
    ax.set_ylabel("cost Q")
    ax.set_title("Learning in the co-simulation engines and in the fmpy master")
    ax.legend(fontsize=8)
    dx.set_ylabel("|Q - Q_fmpy master| / Q")
    dx.set_xlabel("iteration (cycle)")
    dx.legend(fontsize=8)
    return _save(fig, out, "engines.png")


def paper_exact(scenario: Scenario, out: Path, progress: bool) -> dict:
    """The lead scenario as the paper prints it: no safeguard, so cycle 1 runs the printed first
    gains (-300, -5, -6, 1.2), which are not Hurwitz. Returns its cycles, or where it failed."""
    import re

    from .fmu import FmuCallError

    sc = scenario.with_(name=f"{scenario.name}-paper-exact", controller={"safeguard": False})
    try:
        res = master.run(sc, progress=progress, out_dir=out / "paper_exact")
        return {"q": res.q(), "failed": None}
    except FmuCallError as e:
        m = re.search(r"at t = ([0-9.eE+-]+)", str(e))
        t = float(m.group(1)) if m else math.nan
        tf = float(scenario.controller.get("cycle_time", 1.0))
        return {"q": [], "failed": str(e).splitlines()[0][:300], "t": t,
                "cycle": int(t // tf) + 1 if math.isfinite(t) else None}


LEARNER_NAMES = {1: "paper's law", 2: "per-cycle ES", 3: "window least squares"}


def large_case(scenario: Scenario, out: Path, progress: bool) -> dict:
    """The large-uncertainty scenario with learners 1, 2 and 3 (the fmpy master)."""
    return {k: master.run(scenario.with_(name=f"{scenario.name}-learner{k}", controller={"learner": k, "learning": True}),
                          progress=progress, out_dir=out / "large" / f"learner{k}")
            for k in LEARNER_NAMES}


def large_figure(large: dict, scenario: Scenario, out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for k, res in large.items():
        q = res.q()
        ax.semilogy(range(1, len(q) + 1), q, "o-", ms=3, label=f"learner {k}: {LEARNER_NAMES[k]}")
    ax.set_xlabel("iteration (cycle)")
    ax.set_ylabel("cost Q")
    ax.set_title(f"{scenario.name}: the large uncertainty, learners 1-3")
    ax.legend(fontsize=8)
    return _save(fig, out, "large_uncertainty.png")


def schedule_levels(q: list[float]) -> list[int]:
    """The paper's schedule levels per cycle (0, 1 from Q <= Q(1)/2, 2 from Q <= Q(1)/3, latched):
    the level in force during each cycle."""
    levels, level = [], 0
    for x in q:
        levels.append(level)
        level = max(level, 2 if x <= q[0] / 3 else 1 if x <= q[0] / 2 else 0)
    return levels


def learner_of(scenario: Scenario) -> int:
    """The scenario's learning law (the controller's `learner`, 1 the paper's by default)."""
    return int(scenario.controller.get("learner", 1))


def _cycle(n) -> str:
    return str(n) if n is not None else "never"


def claims(runs: dict, exact: dict) -> tuple[list[dict], list[str]]:
    """The paper's qualitative claims next to what the lead scenario's runs show (the paper's
    law: learner 1)."""
    lc = runs["learning"].cycles
    q = [c.Q for c in lc]
    lv = schedule_levels(q)
    first = {lev: next((n + 1 for n, x in enumerate(lv) if x >= lev), None) for lev in (1, 2)}
    med10 = float(np.median(q[-10:]))
    flat_from = next((n + 1 for n in range(len(q)) if max(q[n:]) <= 3 * med10), None)
    z2 = [1e3 * c.z2_end for c in lc]
    z2_passive = 1e3 * runs["passive"].cycles[-1].z2_end
    refused = [c.cycle for c in lc if c.gains_rejected]
    gains = np.array([[c.K1, c.K2, c.K3, c.k] for c in lc[-10:]])
    centre = np.median(gains, axis=0)
    rows = [
        {"claim": "the amplitudes are tuned down to a·Q(1)/2 once Q ≤ Q(1)/2 and to a·Q(1)/3 once Q ≤ Q(1)/3",
         "measured": f"Q(1) = {q[0]:.3g}: the factors are {q[0] / 2:.3g} and {q[0] / 3:.3g}, in force from cycles "
                     f"{_cycle(first[1])} and {_cycle(first[2])}", "holds": bool(q[0] < 2 and first[1])},
        {"claim": "the cost decreases over the iterations (the figure shows about 40)",
         "measured": f"Q {q[0]:.3g} → median of the last 10 cycles {med10:.3g} ({q[0] / med10:.2g}× lower), within 3× "
                     f"of that from cycle {_cycle(flat_from)} on", "holds": bool(med10 < q[0] and (flat_from or 99) > 20)},
        {"claim": "the landing velocity error goes to zero",
         "measured": f"z2(t_f) {z2[0]:+.3g} mm/s in cycle 1 (passive {z2_passive:+.3g}), median |z2| of the last 10 "
                     f"cycles {np.median(np.abs(z2[-10:])):.3g} mm/s", "holds": bool(np.median(np.abs(z2[-10:])) < 0.2 * abs(z2[0]))},
        {"claim": "the learned gains settle",
         "measured": f"the last 10 cycles' gains oscillate with the dither around ({', '.join(f'{g:.4g}' for g in centre)})",
         "holds": bool(np.all(np.std(gains, axis=0) < np.abs(centre)))},
        {"claim": "the printed law runs as it is (no safeguard: the printed first gains)",
         "measured": ("completes" if exact["failed"] is None else
                      f"the air gap closes in cycle {exact.get('cycle')} (t = {exact.get('t'):.4g} s): the first gains "
                      "(-300, -5, -6, 1.2) are not Hurwitz, Q(1) is large, the schedule multiplies the amplitudes up"),
         "holds": exact["failed"] is None},
        {"claim": "(not the paper's: the project's safeguard checks every candidate)",
         "measured": f"refused in cycles {refused if refused else 'none'}", "holds": None},
    ]
    lines = ["## The paper's claims in the paper's regime", "",
             "| the paper | measured here | reproduced |", "|---|---|---|"]
    for r in rows:
        verdict = "–" if r["holds"] is None else "yes" if r["holds"] else "no"
        lines.append(f"| {r['claim']} | {r['measured']} | {verdict} |")
    return rows, lines + [""]


def large_lines(large: dict, file_name: str) -> list[str]:
    """The large case's table: each learner's Q(1), final Q and refusals."""
    lq = {k: res.q() for k, res in large.items()}
    lines = ["## The large uncertainty (" + file_name + "): the paper's law and the project's learners", "",
              "| learner | Q(1) | median Q of the last 10 | / Q(1) | cycles to 0.1·Q(1) | cycles whose candidate was refused |",
              "|---|---|---|---|---|---|"]
    for k, qs in lq.items():
        m = float(np.median(qs[-10:]))
        to = next((n + 1 for n, x in enumerate(qs) if x <= 0.1 * qs[0]), None)
        rej = sum(1 for c in large[k].cycles if c.gains_rejected)
        lines.append(f"| {k} {LEARNER_NAMES[k]} | {qs[0]:.4g} | {m:.4g} | {m / qs[0]:.3g} | {to} | {rej} |")
    return lines + [""]


def run_pair(scenario: Scenario, out: Path, progress: bool, interface: str = "cs") -> dict:
    runs = {}
    for label, learning in (("passive", False), ("learning", True)):
        sc = scenario.with_(name=f"{scenario.name}-{label}", controller={"learning": learning})
        runs[label] = master.run(sc, progress=progress, out_dir=out / label, interface=interface)
    return runs


def timing_at(scenario: Scenario, h: float) -> dict:
    """Wall time of the fmpy master per macro step and per cycle at step h (one passive cycle)."""
    res = master.run(scenario.with_(step_size=h, cycles=1, record_every=0, controller={"learning": False}), progress=False)
    return res.timing


def trace_of_cycle(trace: dict, cycle: int, cycle_time: float) -> dict:
    """The samples of one cycle with t measured from its start (to compare with a reference
    cycle)."""
    idx = [n for n, c in enumerate(trace["cycle"]) if int(c) == cycle]
    t0 = (cycle - 1) * cycle_time
    return {k: [v[n] - t0 if k == "t" else v[n] for n in idx] for k, v in trace.items()}


def last_cycle(trace: dict, cycle: int) -> dict:
    idx = [n for n, c in enumerate(trace["cycle"]) if int(c) == cycle]
    return {k: np.asarray([v[n] for n in idx]) for k, v in trace.items()}


def _save(fig, out: Path, name: str) -> str:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(out / name, dpi=120)
    plt.close(fig)
    return name


def figures(runs: dict, scenario: Scenario, out: Path) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = scenario.cycles
    tf = float(scenario.controller.get("cycle_time", 1.0))
    p = last_cycle(runs["passive"].trace, n)
    l = last_cycle(runs["learning"].trace, n)
    t0 = (n - 1) * tf
    files = []

    def save(fig, name):
        files.append(_save(fig, out, name))

    # Paper figures test1_x and test1_v: position and velocity vs reference, last cycle.
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].plot(l["t"] - t0, 1e3 * l["x_ref"], "k:", label="reference")
    ax[0].plot(p["t"] - t0, 1e3 * p["x"], "--", label="without learning")
    ax[0].plot(l["t"] - t0, 1e3 * l["x"], "-", lw=2, label="with learning")
    ax[0].set_ylabel("position x [mm]")
    ax[0].legend()
    ax[1].plot(l["t"] - t0, 1e3 * l["v_ref"], "k:", label="reference")
    ax[1].plot(p["t"] - t0, 1e3 * p["v"], "--", label="without learning")
    ax[1].plot(l["t"] - t0, 1e3 * l["v"], "-", lw=2, label="with learning")
    ax[1].set_ylabel("velocity v [mm/s]")
    ax[1].set_xlabel(f"time in cycle {n} [s]")
    fig.suptitle("Armature position and velocity vs reference")
    save(fig, "position_velocity.png")

    # test1_v_zoom: velocity at t = t_f.
    fig, ax = plt.subplots(figsize=(7, 4))
    for d, style, label in ((p, "--", "without learning"), (l, "-", "with learning")):
        m = d["t"] - t0 >= 0.9 * tf
        ax.plot(d["t"][m] - t0, 1e3 * d["v"][m], style, lw=2 if style == "-" else 1, label=label)
    m = l["t"] - t0 >= 0.9 * tf
    ax.plot(l["t"][m] - t0, 1e3 * l["v_ref"][m], "k:", label="reference")
    ax.axhline(0, color="grey", lw=0.5)
    ax.set_xlabel(f"time in cycle {n} [s]")
    ax.set_ylabel("velocity v [mm/s]")
    ax.set_title("Landing velocity near t = t_f")
    ax.legend()
    save(fig, "velocity_zoom.png")

    # test1_i, test1_u: coil current and voltage.
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for d, style, label in ((p, "--", "without learning"), (l, "-", "with learning")):
        ax[0].plot(d["t"] - t0, d["i"], style, label=label)
        ax[1].plot(d["t"] - t0, d["u"], style, label=label)
    ax[0].set_ylabel("coil current i [A]")
    ax[1].set_ylabel("coil voltage u [V]")
    ax[1].set_xlabel(f"time in cycle {n} [s]")
    ax[0].legend()
    fig.suptitle("Coil current and voltage")
    save(fig, "current_voltage.png")

    # test1_Q: cost vs iterations.
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, style in (("passive", "o--"), ("learning", "o-")):
        q = runs[label].q()
        ax.semilogy(range(1, len(q) + 1), q, style, ms=3, label="without learning" if label == "passive" else "with learning")
    rej = [c.cycle for c in runs["learning"].cycles if c.gains_rejected]
    if rej:
        qs = {c.cycle: c.Q for c in runs["learning"].cycles}
        ax.semilogy(rej, [qs[c] for c in rej], "x", color="red", label="candidate gains refused (safeguard)")
    ax.set_xlabel("iteration (cycle)")
    ax.set_ylabel("cost Q (errors in mm, mm/s, mm/s²)")
    ax.set_title("Terminal cost Q per iteration")
    ax.legend()
    save(fig, "cost.png")

    # test1_k1..test1_k: gains vs iterations.
    fig, axes = plt.subplots(2, 2, figsize=(8, 6), sharex=True)
    cyc = runs["learning"].cycles
    it = [c.cycle for c in cyc]
    for ax, g, unit in zip(axes.flat, ("K1", "K2", "K3", "k"), ("1/s³", "1/s²", "1/s", "-")):
        ax.plot(it, [getattr(c, g) for c in cyc], "o-", ms=3, label="applied")
        ax.plot(it, [getattr(c, f"{g}_candidate") for c in cyc], ".", color="grey", ms=4, label="proposed by MES")
        ax.set_ylabel(f"{g} [{unit}]")
        ax.set_xlabel("iteration (cycle)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Learned gains per iteration")
    save(fig, "gains.png")
    return files


def convergence_figure(study: dict, out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = study["rows"]
    h = [r["h"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(h, [max(r["Q_rel_error"], 1e-16) for r in rows], "o-", label="|Q - Q_ref| / Q_ref")
    for s in SIGNALS:
        ax.loglog(h, [r[f"dev_{s}"] for r in rows], ".--", label=f"max |{s} - {s}_ref| / range")
    ax.axhline(Q_TOLERANCE, color="grey", lw=0.5)
    ax.axhline(SIGNAL_TOLERANCE, color="grey", lw=0.5, ls=":")
    ax.set_xlabel("communication step h [s]")
    ax.set_ylabel("relative error")
    ax.set_title("One passive cycle: co-simulation vs continuous loop")
    ax.legend(fontsize=7)
    return _save(fig, out, "convergence.png")


def engines_summary(es: dict, runs: dict, scenario: Scenario) -> tuple[dict, list[str]]:
    """The engines' part of summary.json and summary.md."""
    def row_of(engine, h, cycle=1):
        return next((r for r in es["rows"] if r["engine"] == engine and r["h"] == h and r["cycle"] == cycle), None)

    q_master = runs["learning"].q()
    learning = {e: {"Q": r.q(), "Q_last": r.q()[-1], "Q_min": min(r.q()),
                    "us_per_macro_step": r.timing["us_per_macro_step"]} for e, r in es["learning"].items()}
    data = {"Q_reference": es["Q_reference"], "rows": es["rows"], "step_size": es["step_size"], "ssp": es["ssp"],
            "learning": learning}
    lines = [
        "## Co-simulation engines (Jacobi, u held: the SSP sets the controller's coupling to 2)",
        "",
        f"One passive cycle against the same reference (Q = {es['Q_reference']:.6g}); deviations of each signal's "
        "range. fmpy's simulate_ssp runs three cycles (it does not pass the initial values: see its cycle 1).",
        "",
        "| engine | h [s] | cycle | max dev. x | v | i | u | rel. error of Q | µs per step |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in es["rows"]:
        if "failed" in r:
            lines.append(f"| {r['engine']} | {r['h']:g} | – | failed: {r['failed'][:80]} | | | | | |")
            continue
        lines.append(f"| {r['engine']} | {r['h']:g} | {r['cycle']} | {r['dev_x']:.1e} | {r['dev_v']:.1e} "
                     f"| {r['dev_i']:.1e} | {r['dev_u']:.1e} | {r['Q_rel_error']:+.1e} | {r['us_per_macro_step']:.1f} |")
    h = es["step_size"]
    lines += [
        "",
        f"The engines' SSP `{es['ssp']}` uses h = {h:g} s: the largest step at which libcosim and Ecos keep every "
        f"signal within {ENGINE_SIGNAL_TOLERANCE:g} of its range and Q within {ENGINE_Q_TOLERANCE:g}.",
        "",
        f"Learning, {scenario.cycles} cycles: Q(1) → Q(last), min Q "
        f"(fmpy master with output derivatives at h = {scenario.step_size:g} s: {q_master[0]:.4g} → {q_master[-1]:.4g}, "
        f"min {min(q_master):.4g})",
        "",
        "| engine | Q(1) | Q(last) | min Q | µs per step |",
        "|---|---|---|---|---|",
    ]
    for e, d in learning.items():
        lines.append(f"| {e} | {d['Q'][0]:.4g} | {d['Q_last']:.4g} | {d['Q_min']:.4g} | {d['us_per_macro_step']:.1f} |")
    one = {e: row_of(e, 1e-5) for e in ("libcosim", "ecos")}
    if all(one.values()):
        lines += ["", "At h = 1e-5 s: " + "; ".join(
            f"{e} x {r['dev_x']:.1e}, v {r['dev_v']:.1e}, i {r['dev_i']:.1e}, u {r['dev_u']:.1e}, Q {r['Q_rel_error']:+.1e}"
            for e, r in one.items()) + "."]
    return data, lines + [""]


def summarize(scenario, study, runs, timing_1e5, out: Path, wall: float, engines_part=None, stages=None,
              claims_part=None) -> dict:
    def row(label):
        cyc = runs[label].cycles
        last = cyc[-1]
        return {
            "Q_first": cyc[0].Q, "Q_last": last.Q, "Q_min": min(c.Q for c in cyc),
            "Q_median_last10": float(np.median([c.Q for c in cyc[-10:]])),
            "K1": last.K1, "K2": last.K2, "K3": last.K3, "k": last.k,
            "landing_position_error_mm": 1e3 * last.z1_end, "landing_velocity_error_mm_s": 1e3 * last.z2_end,
            "cycles_with_refused_gains": sum(1 for c in cyc if c.gains_rejected),
            "us_per_macro_step": runs[label].timing["us_per_macro_step"],
            "seconds_per_cycle": runs[label].timing["seconds_per_cycle"],
        }

    summary = {
        "scenario": scenario.name,
        "step_size": scenario.step_size,
        "cycles": scenario.cycles,
        "machine": f"{platform.machine()}, {__import__('os').cpu_count()} cores, Python {platform.python_version()}",
        "convergence": study,
        "passive": row("passive"),
        "learning": row("learning"),
        "fmpy_master_at_1e-5": {k: timing_1e5[k] for k in ("us_per_macro_step", "seconds_per_cycle")},
        "wall_seconds": wall,
        "stage_seconds": stages or {},
    }
    p, l = summary["passive"], summary["learning"]
    lines = [
        f"# {scenario.name}: passive vs learning controller",
        "",
        f"Scenario `{scenario.name}`: {scenario.cycles} cycles at h = {scenario.step_size:g} s. "
        f"Machine: {summary['machine']}. Wall time {wall:.0f} s"
        + (" (" + ", ".join(f"{k} {v:.0f} s" for k, v in (stages or {}).items()) + ")" if stages else "") + ".",
        "",
        "| | without learning | with learning |",
        "|---|---|---|",
        f"| Q(1) | {p['Q_first']:.4g} | {l['Q_first']:.4g} |",
        f"| Q(last cycle) | {p['Q_last']:.4g} | {l['Q_last']:.4g} |",
        f"| min Q over the run | {p['Q_min']:.4g} | {l['Q_min']:.4g} |",
        f"| median Q of the last 10 cycles | {p['Q_median_last10']:.4g} | {l['Q_median_last10']:.4g} |",
        f"| final gains K1, K2, K3, k | {p['K1']:.4g}, {p['K2']:.4g}, {p['K3']:.4g}, {p['k']:.4g} "
        f"| {l['K1']:.4g}, {l['K2']:.4g}, {l['K3']:.4g}, {l['k']:.4g} |",
        f"| landing position error z1(t_f), last cycle | {p['landing_position_error_mm']:.4g} mm "
        f"| {l['landing_position_error_mm']:.4g} mm |",
        f"| landing velocity error z2(t_f), last cycle | {p['landing_velocity_error_mm_s']:.4g} mm/s "
        f"| {l['landing_velocity_error_mm_s']:.4g} mm/s |",
        f"| cycles whose MES gains the safeguard refused | {p['cycles_with_refused_gains']} | {l['cycles_with_refused_gains']} |",
        f"| fmpy master: µs per macro step, s per cycle | {p['us_per_macro_step']:.1f}, {p['seconds_per_cycle']:.2f} "
        f"| {l['us_per_macro_step']:.1f}, {l['seconds_per_cycle']:.2f} |",
        "",
        f"z(t_f) is taken at the last communication point before the reset (t = I·t_f − h). "
        f"At h = 1e-5 s the fmpy master takes {timing_1e5['us_per_macro_step']:.1f} µs per macro step, "
        f"{timing_1e5['seconds_per_cycle']:.2f} s per cycle.",
        "",
        "## Convergence study (one passive cycle vs the continuous-time reference)",
        "",
        f"Reference (monolithic, Dop853 rtol 1e-11): Q = {study['Q_reference']:.6g}.",
        "",
        "| h [s] | Q | rel. error of Q | max dev. x | v | i | u | passes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in study["rows"]:
        lines.append(
            f"| {r['h']:g} | {r['Q']:.6g} | {r['Q_rel_error']:.1e} | {r['dev_x']:.1e} | {r['dev_v']:.1e} "
            f"| {r['dev_i']:.1e} | {r['dev_u']:.1e} | {'yes' if r['passes'] else 'no'} |"
        )
    me = study.get("model_exchange")
    if me is not None:
        lines.append(
            f"| Model Exchange (scipy DOP853, rtol {me['rtol']:g}) | {me['Q']:.9g} | {me['Q_rel_error']:.1e} "
            f"| {me['dev_x']:.1e} | {me['dev_v']:.1e} | {me['dev_i']:.1e} | {me['dev_u']:.1e} "
            f"| {'yes' if me['passes'] else 'no'} |")
    lines += ["", "Deviations are relative to each signal's range over the cycle; the criteria are "
              f"{Q_TOLERANCE:g} on Q and {SIGNAL_TOLERANCE:g} on the signals"
              + (f" ({ME_TOLERANCE:g} on both for Model Exchange, whose samples are the solver's dense output: "
                 f"{me['seconds_per_cycle']:.2f} s per cycle, {me['stats']['accepted_steps']} steps)"
                 if me is not None else "") + ".", ""]
    if claims_part is not None:
        rows, more, exact = claims_part
        summary["claims"], summary["paper_exact"] = rows, exact
        lines += more
    if engines_part is not None:
        summary["engines"], more = engines_part
        lines += more
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text("\n".join(lines))
    return summary


def main(argv=None) -> int:
    ap = Parser(prog="em-mes experiment", description="The paper's experiment: passive vs learning controller.")
    default = paths.ROOT / "scenarios" / "paper_regime.json" if paths.ROOT else None
    ap.add_argument("scenario", nargs="?" if default else None, default=str(default) if default else None,
                    help="the scenario (default: the checkout's scenarios/paper_regime.json)")
    ap.add_argument("--large", default=None,
                    help="also the large-uncertainty scenario with learners 1-3 (the main job: scenarios/paper.json)")
    ap.add_argument("--engines", action="store_true",
                    help="also the co-simulation engines (libcosim, Ecos, fmpy's simulate_ssp) on the large scenario, "
                         "else on the scenario")
    ap.add_argument("--engine-steps", type=step_list, default=ENGINE_STEPS, metavar="H,H,...",
                    help="the engines' convergence table at these steps [s] (default: "
                         + ",".join(f"{h:g}" for h in ENGINE_STEPS) + "; fmpy's simulate_ssp at those of "
                         + ",".join(f"{h:g}" for h in FMPY_SSP_STEPS) + " among them)")
    ap.add_argument("--out", default=None, help="output directory (default ./experiment-<scenario name>)")
    ap.add_argument("--cycles", type=positive_int, default=None, help="override the cycles of every run")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--interface", choices=("cs", "me"), default="cs",
                    help="the passive and learning runs through Co-Simulation (default) or Model Exchange (scipy "
                         "DOP853 over both FMUs' states, rtol 1e-11)")
    args = ap.parse_args(argv)
    if args.engine_steps != ENGINE_STEPS and not args.engines:
        ap.error("argument --engine-steps: the steps of the engines' table, which only --engines runs")
    t0 = time.perf_counter()
    scenario = Scenario.load(args.scenario)
    large = Scenario.load(args.large) if args.large else None
    if args.cycles:
        scenario = scenario.with_(cycles=args.cycles, record_cycles=[1, args.cycles])
        large = large.with_(cycles=args.cycles, record_cycles=[1, args.cycles]) if large else None
    for sc in (scenario, large):
        if sc is not None:
            master.check(sc)
    out = Path(args.out) if args.out else paths.results_dir() / f"experiment-{scenario.name}"
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.quiet
    paper_law = learner_of(scenario) == 1
    engine_case = large if large is not None else scenario
    n = 6
    stages = {}
    mark = time.perf_counter()

    def stage(name):
        nonlocal mark
        now = time.perf_counter()
        stages[name] = now - mark
        mark = now

    print(f"[1/{n}] convergence study for {scenario.name} (one passive cycle per step size)")
    study = convergence_study(scenario, out, progress)
    stage("convergence study")
    chosen = next(r for r in study["rows"] if r["h"] == scenario.step_size)
    if not chosen["passes"]:
        print(f"em-mes experiment: {scenario.source}: step {scenario.step_size} s fails the convergence criteria: "
              f"{chosen}", file=sys.stderr)
        return 1
    print(f"[2/{n}] {scenario.name}: passive and learning runs, {scenario.cycles} cycles each at "
          f"h = {scenario.step_size:g} s" + ("; the paper-exact run" if paper_law else ""))
    runs = run_pair(scenario, out, progress, args.interface)
    exact = paper_exact(scenario, out, progress) if paper_law else None
    timing_1e5 = timing_at(scenario, 1e-5)
    stage("the paper's regime" if paper_law else scenario.name)
    large_runs = None
    if large is not None:
        print(f"[3/{n}] {large.name}: learners 1-3, {large.cycles} cycles each")
        large_runs = large_case(large, out, progress)
        stage("the large uncertainty")
    else:
        print(f"[3/{n}] no large case (--large)")
    print(f"[4/{n}] figures")
    files = figures(runs, scenario, out) + [convergence_figure(study, out)]
    if large_runs is not None:
        files.append(large_figure(large_runs, large, out))
    stage("figures")
    engines_part = None
    if args.engines:
        print(f"[5/{n}] the co-simulation engines on {engine_case.name}: libcosim, Ecos, fmpy's simulate_ssp")
        es = engine_study(engine_case, out, progress, args.engine_steps)
        pair = {"learning": large_runs[1]} if large_runs is not None else runs
        files.append(engines_figure(es, pair, engine_case, out))
        engines_part = engines_summary(es, pair, engine_case)
        stage("engines")
    else:
        print(f"[5/{n}] no engines (--engines)")
    print(f"[6/{n}] summary")
    if paper_law:
        claim_rows, claim_lines = claims(runs, exact)
    else:
        claim_rows, claim_lines = [], [
            "## The paper's claims", "",
            f"Not graded: they are claims about the paper's law (learner 1), and {scenario.name} runs learner "
            f"{learner_of(scenario)} ({LEARNER_NAMES.get(learner_of(scenario), '?')}).", ""]
    if large_runs is not None:
        claim_lines += large_lines(large_runs, Path(args.large).name)
    summary = summarize(scenario, study, runs, timing_1e5, out, time.perf_counter() - t0, engines_part, stages,
                        (claim_rows, claim_lines, exact))
    print((out / "summary.md").read_text())
    print(f"wrote {', '.join(files)} and summary.md to {out}")
    return 0 if summary else 1


if __name__ == "__main__":
    sys.exit(main())
