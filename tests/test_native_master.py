"""The native master (tools/src/native/, `native-master`) against the fmpy master (em_mes.master).

Self-contained: builds the binary (and packages the FMUs) with cargo, runs both masters on the
same short scenario (2 cycles at h = 1e-4 s, learning on, trace recorded) and compares
cycles.csv and trace.csv to 1e-9 relative; they are in fact byte-identical (same FMUs, same
call sequence, same time values t = k*h, same float formatting). Also: the branch mode
(FMU states saved after a warm-up and restored) reproduces bit for bit the continuation of an
unbranched run, and FMU errors reach the user with the FMU's reason.
"""

from __future__ import annotations

import json
import subprocess
import warnings
from pathlib import Path

import pytest

from em_mes import master, paths
from em_mes.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent

EXE = ROOT / "target" / "release" / "native-master"
REL = 1e-9


def build_native_master() -> Path:
    """Package the FMUs and build the native master (no-ops when up to date). If the packager
    refuses (another change to a variable table in progress) but dist/ has both FMUs, those are
    used: these tests compare masters on the same FMUs, the packager has its own tests."""
    pack = subprocess.run(["cargo", "run", "--release", "-q", "-p", "tools", "--bin", "fmu-pack", "--", "build"],
                          cwd=ROOT, capture_output=True, text=True)
    if pack.returncode != 0:
        fmus = [ROOT / "dist" / "em_actuator.fmu", ROOT / "dist" / "mes_controller.fmu"]
        if not all(f.exists() for f in fmus):
            raise RuntimeError(f"fmu-pack build failed:\n{pack.stderr}")
        warnings.warn(f"fmu-pack build failed, using the FMUs in dist/: {pack.stderr.strip()[-300:]}")
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "tools", "--bin", "native-master"], cwd=ROOT, check=True)
    exe = ROOT / "target" / "release" / "native-master"
    assert exe.exists()
    return exe


@pytest.fixture(scope="module")
def native_master() -> Path:
    return build_native_master()


def short_scenario(**changes) -> Scenario:
    base = Scenario.load(ROOT / "scenarios" / "paper.json")
    fields = {"name": "cross-check", "cycles": 2, "step_size": 1e-4, "record_every": 10, "record_cycles": [], **changes}
    return base.with_(**fields)


def run_native(exe: Path, *args, check=True) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe), *map(str, args)], cwd=ROOT, capture_output=True, text=True, check=check)


def close(a: float, b: float) -> bool:
    return a == b or abs(a - b) <= REL * max(abs(a), abs(b))


def assert_tables_agree(native: dict, fmpy: dict, what: str) -> float:
    """Same columns, same length, every value within 1e-9 relative; returns the max difference."""
    assert list(native) == list(fmpy), f"{what}: columns {list(native)} vs {list(fmpy)}"
    worst = 0.0
    for col in fmpy:
        assert len(native[col]) == len(fmpy[col]), f"{what}.{col}: {len(native[col])} vs {len(fmpy[col])} rows"
        for n, (a, b) in enumerate(zip(native[col], fmpy[col])):
            assert close(a, b), f"{what}.{col}[{n}]: native {a!r} vs fmpy {b!r}"
            if a != b:
                worst = max(worst, abs(a - b) / max(abs(a), abs(b)))
    return worst


def columns(rows: list[dict]) -> dict:
    return {k: [r[k] for r in rows] for k in rows[0]}


@pytest.fixture(scope="module")
def both_runs(native_master, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cross")
    sc = short_scenario()
    sc.save(tmp / "scenario.json")
    native = run_native(native_master, "run", tmp / "scenario.json", "--out", tmp / "native", "--quiet")
    master.run(sc, progress=False, out_dir=tmp / "fmpy")
    return tmp, native


def test_cycles_and_trace_agree_with_the_fmpy_master(both_runs):
    tmp, _ = both_runs
    n, f = master.read_cycles(tmp / "native" / "cycles.csv"), master.read_cycles(tmp / "fmpy" / "cycles.csv")
    assert len(f) == 2 and f[0]["gains_rejected"] == 1.0  # the paper's first candidate is refused
    worst = assert_tables_agree(columns(n), columns(f), "cycles.csv")
    nt, ft = master.read_trace(tmp / "native" / "trace.csv"), master.read_trace(tmp / "fmpy" / "trace.csv")
    assert len(ft["t"]) == 2 * (10_000 // 10 - 1)
    worst = max(worst, assert_tables_agree(nt, ft, "trace.csv"))
    assert worst <= REL


def test_the_output_files_are_byte_identical(both_runs):
    """Same calls, same time values, same formatting (Python's repr): bit-identical results."""
    tmp, _ = both_runs
    for name in ("cycles.csv", "trace.csv"):
        a, b = (tmp / "native" / name).read_text(), (tmp / "fmpy" / name).read_text()
        assert a == b, f"{name} differs"


def test_run_json_has_the_fmpy_masters_fields(both_runs):
    tmp, native = both_runs
    n = json.loads((tmp / "native" / "run.json").read_text())
    f = json.loads((tmp / "fmpy" / "run.json").read_text())
    assert set(f) <= set(n)
    assert set(f["timing"]) <= set(n["timing"])
    assert n["fmus"] == f["fmus"]
    assert n["scenario"]["cycles"] == 2 and n["scenario"]["step_size"] == 1e-4
    assert n["timing"]["macro_steps"] == f["timing"]["macro_steps"] == 20_000
    assert n["timing"]["peak_rss_kib"] > 0
    assert "cycle 2: Q = " in native.stdout


def test_branch_from_saved_states_reproduces_the_continuation(native_master, tmp_path):
    """Warm up 1 cycle, save both FMU states, run a different variant (another step size),
    restore, and continue 2 cycles: bit-identical to cycles 2-3 of an unbranched run."""
    sc = short_scenario(cycles=3, record_every=50)
    sc.save(tmp_path / "scenario.json")
    run_native(native_master, "run", tmp_path / "scenario.json", "--out", tmp_path / "straight", "--quiet")
    out = run_native(native_master, "branch", tmp_path / "scenario.json", "--warmup", 1,
                     "--variant", "finer:cycles=1,step_size=5e-5", "--variant", "cont:cycles=2",
                     "--out", tmp_path / "branch", "--quiet")
    assert "variant cont" in out.stdout
    straight = (tmp_path / "straight" / "cycles.csv").read_text().splitlines()
    warm = (tmp_path / "branch" / "warmup" / "cycles.csv").read_text().splitlines()
    cont = (tmp_path / "branch" / "cont" / "cycles.csv").read_text().splitlines()
    finer = (tmp_path / "branch" / "finer" / "cycles.csv").read_text().splitlines()
    assert warm == straight[:2]
    assert cont == [straight[0]] + straight[2:4], "the restored branch differs from the continuation"
    # The other variant did run from the same state with another step: cycle 2 starts from the
    # same gains but its Q differs (different sampling).
    s2, f2 = straight[2].split(","), finer[1].split(",")
    assert f2[:10] == s2[:10] and f2[10] != s2[10]
    tr_straight = (tmp_path / "straight" / "trace.csv").read_text().splitlines()
    tr_warm = (tmp_path / "branch" / "warmup" / "trace.csv").read_text().splitlines()
    tr_cont = (tmp_path / "branch" / "cont" / "trace.csv").read_text().splitlines()
    assert tr_warm + tr_cont[1:] == tr_straight
    summary = json.loads((tmp_path / "branch" / "branch.json").read_text())
    assert [v["name"] for v in summary["variants"]] == ["finer", "cont"]
    assert summary["variants"][0]["step_size"] == 5e-5


def test_fmu_errors_name_the_fmu_the_call_the_variable_and_the_reason(native_master, tmp_path):
    sc = short_scenario(plant={"mass": -1.0})
    sc.save(tmp_path / "bad.json")
    out = run_native(native_master, "run", tmp_path / "bad.json", "--out", tmp_path / "bad", "--quiet", check=False)
    assert out.returncode != 0
    err = out.stderr
    assert "plant: fmi2SetReal(mass) returned Error" in err, err
    assert "outside" in err and "mass" in err, err
    with pytest.raises(master.FmuCallError) as fmpy_error:
        master.run(sc, progress=False)
    assert "plant: fmi2SetReal(mass) returned Error" in str(fmpy_error.value)


def test_unknown_variables_and_bad_steps_are_refused(native_master, tmp_path):
    sc = short_scenario(controller={"no_such_parameter": 1.0})
    sc.save(tmp_path / "bad.json")
    out = run_native(native_master, "run", tmp_path / "bad.json", "--quiet", check=False)
    assert out.returncode != 0 and "no variable 'no_such_parameter'" in out.stderr
    sc = short_scenario(step_size=3e-5)
    sc.save(tmp_path / "bad_step.json")
    out = run_native(native_master, "run", tmp_path / "bad_step.json", "--quiet", check=False)
    assert out.returncode != 0 and "does not divide cycle_time" in out.stderr


def test_help_lists_the_commands(native_master):
    out = run_native(native_master, "help")
    for cmd in ("run", "branch", "campaign", "bench"):
        assert f"\n  {cmd} " in out.stdout, out.stdout


def test_branch_variants_set_tunable_parameters(native_master, tmp_path):
    """With external gains, K1_external..k_external are tunable: variants set them after the
    restore (they apply from the next cycle start); a fixed parameter is refused up front."""
    from fmpy import read_model_description

    names = {v.name: v for v in read_model_description(str(paths.controller_fmu())).modelVariables}
    if "K1_external" not in names or names["K1_external"].variability != "tunable":
        pytest.skip("this controller FMU has no tunable external gains")
    sc = short_scenario(controller={"external_gains": True}, record_every=0)
    sc.save(tmp_path / "ext.json")
    run_native(native_master, "branch", tmp_path / "ext.json", "--warmup", 1, "--variant", "base:cycles=2",
               "--variant", "stiff:cycles=2,K1_external=-1000,K2_external=-300,K3_external=-30",
               "--out", tmp_path / "b", "--quiet")
    rows = {v: master.read_cycles(tmp_path / "b" / v / "cycles.csv") for v in ("base", "stiff")}
    assert [(r["cycle"], r["K1"]) for r in rows["base"]] == [(2, -500.0), (3, -500.0)]
    assert [(r["cycle"], r["K1"], r["K2"]) for r in rows["stiff"]] == [(2, -500.0, -125.0), (3, -1000.0, -300.0)]
    assert rows["stiff"][0]["Q"] == rows["base"][0]["Q"] and rows["stiff"][1]["Q"] != rows["base"][1]["Q"]
    out = run_native(native_master, "branch", tmp_path / "ext.json", "--warmup", 1,
                     "--variant", "bad:cycles=1,learning=false", "--quiet", "--out", tmp_path / "c", check=False)
    assert out.returncode != 0 and "cannot be set after initialization" in out.stderr
    assert "K1_external" in out.stderr  # the FMU's tunable parameters are listed
