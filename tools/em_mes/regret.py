"""The regret of the learners to the true optimum, from learner-bench runs on the integral cost
and the optima of em-mes optimum:

    em-mes regret results/learner_bench_cost2/runs.json [more runs.json] \\
        --optima data/optima_cost2.json --out results/regret [--figure-copy docs/regret.png]

r(I) = (Q(I) - Q*) / (Q(1) - Q*) per cycle I, with Q(I) the cost the run measured (through the
FMUs) and Q* the reference's optimum over the same box (data/optima_cost2.json). A run's
scenarios are matched to the optima by name: the learner benchmark's draws of the held-out
campaign seed are the optima's "held-out-draw<i>". Per learner: the median and worst regret
after 10, 20 and 40 cycles, the cycles to r <= 0.01 (median and worst; never: -), over the tuned
and the held-out scenarios apart. The figure (regret.png) shows the median and the worst curve.
Note: Q(I) comes from a co-simulation at the benchmark's step (h = 5e-4 s: Q within about 1e-3 of
the reference), so a regret below about 1e-3 Q*/(Q(1) - Q*) is not resolved.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .args import Parser
from .optimum import HELD_OUT_SEED

TARGET = 0.01
AFTER = (10, 20, 40)


def regret_rows(runs: list[dict], optima: dict, held_out: bool) -> list[dict]:
    """Each run with its regret curve (runs of scenarios without an optimum are left out)."""
    out = []
    for r in runs:
        name = ("held-out-" if held_out else "") + r["scenario"]
        opt = optima["scenarios"].get(name)
        if opt is None or not r.get("J") or r.get("Q1") is None:
            continue
        q = np.asarray(r["J"]) * r["Q1"]
        qs = opt["Q_star"]
        out.append({"learner": r["learner"], "scenario": name, "kind": opt["kind"],
                    "regret": ((q - qs) / (q[0] - qs)).tolist(), "failed": r.get("failed")})
    return out


def first_below(curve, target=TARGET):
    hits = [i + 1 for i, v in enumerate(curve) if v <= target]
    return hits[0] if hits else None


def table(rows: list[dict], learners: list[str]) -> str:
    lines = ["| learner | scenarios | " + " | ".join(f"r({n}) median / worst" for n in AFTER)
             + f" | cycles to r ≤ {TARGET:g}: median / worst | ended early |",
             "|---|---|" + "---|" * len(AFTER) + "---|---|"]
    for kind in ("tuned", "held-out"):
        for name in learners:
            rs = [r for r in rows if r["learner"] == name and r["kind"] == kind]
            if not rs:
                continue
            cells = []
            for n in AFTER:
                v = [r["regret"][n - 1] for r in rs if len(r["regret"]) >= n]
                cells.append(f"{np.median(v):.3g} / {max(v):.3g}" if v else "-")
            c = [first_below(r["regret"]) for r in rs]
            reached = [x for x in c if x is not None]
            med = f"{np.median([x if x is not None else np.inf for x in c]):.0f}" if len(reached) * 2 > len(c) else "-"
            worst = f"{max(reached)}" if len(reached) == len(c) else f"- ({len(c) - len(reached)} never)"
            early = sum(1 for r in rs if r["failed"])
            lines.append(f"| {name} | {len(rs)} {kind} | " + " | ".join(cells) + f" | {med} / {worst} | {early} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], learners: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in learners if any(r["learner"] == n for r in rows)]
    fig, axes = plt.subplots(1, len(names), figsize=(3.0 * len(names), 3.4), sharey=True, squeeze=False)
    for ax, name in zip(axes[0], names):
        for kind, color in (("tuned", "C0"), ("held-out", "C3")):
            rs = [r["regret"] for r in rows if r["learner"] == name and r["kind"] == kind]
            if not rs:
                continue
            n = max(len(x) for x in rs)
            m = np.full((len(rs), n), np.nan)
            for i, x in enumerate(rs):
                m[i, :len(x)] = np.maximum(x, 1e-6)
            c = np.arange(1, n + 1)
            ax.semilogy(c, np.nanmedian(m, axis=0), color=color, label=f"{kind}: median")
            ax.semilogy(c, np.nanmax(m, axis=0), color=color, ls="--", lw=0.8, label=f"{kind}: worst")
        ax.axhline(TARGET, color="k", ls=":", lw=0.8)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("cycle")
    axes[0][0].set_ylabel("regret (Q − Q*)/(Q(1) − Q*)")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> int:
    ap = Parser(prog="em-mes regret", description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="learner-bench runs.json files (cost_kind 2)")
    ap.add_argument("--optima", required=True, help="em-mes optimum's JSON")
    ap.add_argument("--out", default="regret")
    ap.add_argument("--figure-copy", default="")
    args = ap.parse_args(argv)
    optima = json.loads(Path(args.optima).read_text())
    rows, learners = [], []
    for f in args.runs:
        d = json.loads(Path(f).read_text())
        ctrl = json.loads(d["args"].get("controller") or "{}")
        if ctrl.get("cost_kind") != 2 or float(ctrl.get("C_u", 0.0)) != optima["cost"]["C_u"]:
            raise ValueError(f"{f}: its runs are not on the optima's cost (cost_kind 2, C_u {optima['cost']['C_u']}): {ctrl}")
        held_out = d["args"].get("campaign_seed") == HELD_OUT_SEED
        rows += regret_rows(d["runs"], optima, held_out)
        learners += [n for n in d["args"]["learners"].split(",") if n not in learners]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = table(rows, learners)
    (out / "regret.md").write_text(text)
    (out / "regret.json").write_text(json.dumps({"rows": rows, "optima": args.optima}, indent=1) + "\n")
    figure(rows, learners, out / "regret.png")
    if args.figure_copy:
        import shutil

        shutil.copy2(out / "regret.png", args.figure_copy)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
