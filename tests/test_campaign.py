"""The native robustness campaign (`native-master campaign`): deterministic draws inside the
stated bounds, the same results on 1 and 2 threads, and its table, JSON and figure."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest

from test_native_master import build_native_master

ROOT = Path(__file__).resolve().parent.parent
SHORT = ["--draws", "3", "--cycles", "2", "--step-size", "1e-4", "--quiet"]


@pytest.fixture(scope="module")
def native_master() -> Path:
    return build_native_master()


def campaign(exe, out, *extra):
    return subprocess.run([str(exe), "campaign", str(ROOT / "scenarios" / "paper.json"), *SHORT, "--out", str(out), *extra],
                          cwd=ROOT, capture_output=True, text=True, check=True)


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_campaign_is_deterministic_and_inside_its_bounds(native_master, tmp_path):
    run = campaign(native_master, tmp_path / "two", "--threads", "2")
    campaign(native_master, tmp_path / "one", "--threads", "1", "--no-figure")
    a, b = (tmp_path / "two" / "campaign.csv").read_text(), (tmp_path / "one" / "campaign.csv").read_text()
    assert a == b, "the results depend on the number of threads"
    r = rows(tmp_path / "two" / "campaign.csv")
    assert [int(x["draw"]) for x in r] == [0, 1, 2]
    info = json.loads((tmp_path / "two" / "campaign.json").read_text())["campaign"]
    assert info["bound_stiffness"] == pytest.approx(158.0) and info["bound_damping"] == pytest.approx(0.0753)
    for x in r:
        assert abs(float(x["delta_stiffness"])) <= 158.0 and abs(float(x["delta_damping"])) <= 0.0753
        assert x["passive_error"] == "" and x["learning_error"] == ""
        # Learning off: the same cost every cycle (to rounding); learning on starts from the same Q(1).
        assert float(x["passive_ratio"]) == pytest.approx(1.0, rel=1e-6)
        assert float(x["learning_Q1"]) == float(x["passive_Q1"])
    # Each run's cycles.csv, and a different seed gives different draws.
    assert len(list((tmp_path / "two" / "runs").glob("*/cycles.csv"))) == 6
    md = (tmp_path / "two" / "campaign.md").read_text()
    assert "| draw |" in md and "On a cluster" in md
    assert (tmp_path / "two" / "campaign.png").stat().st_size > 10_000, run.stderr
    other = campaign(native_master, tmp_path / "seed2", "--seed", "2", "--no-figure")
    assert other.returncode == 0
    assert rows(tmp_path / "seed2" / "campaign.csv")[0]["delta_stiffness"] != r[0]["delta_stiffness"]
