"""em_mes.campaign: the robustness campaign on dask.distributed (LocalCluster) with the fmpy
master as the task, on N = 2 short draws; it must give the native campaign's campaign.csv.

Starts a LocalCluster of worker processes (a few seconds); deselect with `-k "not dask"`.
Skipped when dask.distributed is not installed.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

pytest.importorskip("dask.distributed")

ROOT = Path(__file__).resolve().parent.parent

from em_mes import campaign as campaign_dask  # noqa: E402
from test_native_master import build_native_master  # noqa: E402

ARGS = ["--draws", "2", "--cycles", "2", "--step-size", "1e-4"]


def test_dask_campaign_matches_the_native_campaign(tmp_path):
    exe = build_native_master()
    scenario = str(ROOT / "scenarios" / "paper.json")
    assert campaign_dask.main([scenario, *ARGS, "--workers", "2", "--out", str(tmp_path / "dask"), "--no-figure"]) == 0
    subprocess.run([str(exe), "campaign", scenario, *ARGS, "--quiet",
                    "--no-figure", "--out", str(tmp_path / "native")], cwd=ROOT, check=True, capture_output=True)
    dask_csv = (tmp_path / "dask" / "campaign.csv").read_text()
    assert dask_csv == (tmp_path / "native" / "campaign.csv").read_text()
    assert len(dask_csv.splitlines()) == 3


def test_draws_are_the_native_generators():
    # SplitMix64 from seed 0 (reference values, also checked in tools/src/campaign.rs).
    r = campaign_dask.SplitMix64(0)
    assert r.next_u64() == 0xE220A8397B1DCDAF and r.next_u64() == 0x6E789E6AA1B965F4
    d = campaign_dask.draws(100, 3, 158.0, 0.0753)
    assert all(abs(x["delta_stiffness"]) <= 158.0 and abs(x["delta_damping"]) <= 0.0753 for x in d)
