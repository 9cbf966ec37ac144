"""The `em-mes` command guards its user: every bad argument or scenario key is one line on
stderr naming the file and the key (with the nearest name where there is one) and a non-zero
exit, never a traceback; outputs go where the command runs (or to --out), never into the
checkout; `em-mes experiment` runs the scenario it is given and only that; `em-mes plot` draws a
run directory's Q and gains per cycle."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.json"
FAST = ["--cycles", "1", "--step-size", "5e-4", "--quiet"]


def em_mes(*args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "em_mes", *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=900)


def one_line_error(done: subprocess.CompletedProcess, *parts: str, status: int | None = None) -> str:
    """The command failed with one line on stderr that holds every part, and no traceback."""
    err = done.stderr.strip()
    assert done.returncode != 0, (done.stdout, err)
    if status is not None:
        assert done.returncode == status, (done.returncode, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for part in parts:
        assert part in err, (part, err)
    return err


def scenario_file(tmp_path, file_name="s.json", base=PAPER, **changes) -> Path:
    data = json.loads(base.read_text())
    for key, value in changes.items():
        if key in ("plant", "controller"):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    path = tmp_path / file_name
    path.write_text(json.dumps(data, indent=2))
    return path


@pytest.mark.parametrize("option, value", [("--cycles", "0"), ("--cycles", "-3"), ("--cycles", "2.5"),
                                           ("--cycles", "x"), ("--step-size", "0"), ("--step-size", "-1e-5"),
                                           ("--step-size", "nan"), ("--step-size", "abc")])
def test_a_bad_number_on_the_command_line_is_refused_in_one_line(option, value, tmp_path):
    done = em_mes("run", PAPER, option, value, cwd=tmp_path)
    one_line_error(done, "em-mes run:", f"argument {option}:", repr(value), status=2)
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("verb, args", [("experiment", ["--cycles", "0"]), ("experiment", ["--engine-steps", "2e-4,0"]),
                                        ("experiment", ["--engine-steps", "2e-4,x"]),
                                        ("experiment", ["--engine-steps", "2e-4"]), ("engine", ["ecos", "x.ssp", "--step-size", "-1"]),
                                        ("ssp", ["--step-size", "0"]), ("bench", ["--cycles", "-1"])])
def test_the_other_verbs_refuse_bad_numbers_too(verb, args, tmp_path):
    done = em_mes(verb, *([PAPER] if verb in ("experiment", "ssp", "bench") else []), *args, cwd=tmp_path)
    one_line_error(done, f"em-mes {verb}: argument", status=2)


def test_a_missing_file_and_broken_json_name_the_file_and_the_line(tmp_path):
    one_line_error(em_mes("run", tmp_path / "nosuch.json", cwd=tmp_path), "nosuch.json: no such file", status=1)
    broken = tmp_path / "broken.json"
    broken.write_text('{\n  "name": "b",\n  "cycles": 2\n  "step_size": 1e-4\n}\n')
    one_line_error(em_mes("run", broken, cwd=tmp_path), f"{broken}:4:3: not valid JSON: Expecting ','", status=1)


@pytest.mark.parametrize("changes, parts", [
    ({"stepsize": 1e-4}, ["key 'stepsize': unknown; did you mean 'step_size'?"]),
    ({"cycles": 0}, ["key 'cycles': must be at least 1, not 0"]),
    ({"cycles": -3}, ["key 'cycles': must be at least 1, not -3"]),
    ({"coupling": "jakobi"}, ["key 'coupling': must be one of", "did you mean 'jacobi'?"]),
    ({"plant": {"delta_stifness": 1.0}}, ["key 'plant.delta_stifness': em_actuator has no variable 'delta_stifness';",
                                         "did you mean 'delta_stiffness'?"]),
    ({"controller": {"amplitude_shedule": True}}, ["key 'controller.amplitude_shedule':", "mes_controller",
                                                   "did you mean 'amplitude_schedule'?"]),
    ({"controller": {"learner": "2"}}, ["key 'controller.learner': must be a number or a boolean"]),
    ({"controller": {"learner": 2.5}}, ["key 'controller.learner': mes_controller's 'learner' is an Integer variable"]),
])
def test_a_bad_scenario_key_is_one_line_naming_the_file_and_the_key(changes, parts, tmp_path):
    path = scenario_file(tmp_path, **changes)
    for verb, quiet in (("run", ["--quiet"]), ("experiment", ["--quiet"]), ("ssp", [])):
        one_line_error(em_mes(verb, path, *quiet, cwd=tmp_path), f"em-mes {verb}: {path}: ", *parts, status=1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]  # refused before anything ran


def test_the_former_key_exchange_runs_with_a_one_line_warning(tmp_path):
    path = scenario_file(tmp_path, exchange="held")
    done = em_mes("run", path, *FAST, "--out", tmp_path / "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() == (f"em-mes run: warning: {path}: the scenario key 'exchange' is deprecated: "
                                   "call it 'coupling'"), done.stderr
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert info["scenario"]["coupling"] == "held" and "exchange" not in info["scenario"]


def test_an_unknown_verb_suggests_the_nearest(tmp_path):
    one_line_error(em_mes("rn", PAPER, cwd=tmp_path), "em-mes: unknown command 'rn'; did you mean 'run'?", status=2)


def test_outputs_go_where_the_command_runs_never_into_the_checkout(tmp_path):
    results = ROOT / "results" / "paper"
    before = (results / "cycles.csv").stat().st_mtime_ns if (results / "cycles.csv").exists() else None
    done = em_mes("run", PAPER, *FAST, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "paper" / "cycles.csv").exists() and (tmp_path / "paper" / "run.json").exists()
    after = (results / "cycles.csv").stat().st_mtime_ns if (results / "cycles.csv").exists() else None
    assert after == before
    ssp = em_mes("ssp", PAPER, "--step-size", "1e-4", cwd=tmp_path)
    assert ssp.returncode == 0 and (tmp_path / "paper.ssp").exists(), ssp.stderr


def test_plot_draws_a_run_directorys_q_and_gains_and_refuses_what_is_not_one(tmp_path):
    run = tmp_path / "two"
    done = em_mes("run", PAPER, "--cycles", "2", "--step-size", "5e-4", "--quiet", "--out", run, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    done = em_mes("plot", run, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    png = (tmp_path / "two-cycles.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    done = em_mes("plot", run, "-o", tmp_path / "figs" / "q.png", cwd=tmp_path)
    assert done.returncode == 0 and (tmp_path / "figs" / "q.png").exists(), done.stderr
    one_line_error(em_mes("plot", tmp_path / "nowhere", cwd=tmp_path), "nowhere: no such directory", status=1)
    (tmp_path / "empty").mkdir()
    one_line_error(em_mes("plot", tmp_path / "empty", cwd=tmp_path), "cycles.csv: no such file", status=1)
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "cycles.csv").write_text("a,b\n1,2\n")
    one_line_error(em_mes("plot", tmp_path / "bad", cwd=tmp_path), "cycles.csv:1: not a cycles.csv", status=1)


def test_the_experiment_on_a_changed_scenario_runs_that_scenario_only(tmp_path):
    """No large case, no engines unless asked; the paper law's claims are not graded for
    another learner; the output directory is in the working directory."""
    path = scenario_file(tmp_path, "mine.json", ROOT / "scenarios" / "paper_regime.json",
                         **{"name": "mine", "controller": {"learner": 2}})
    done = em_mes("experiment", path, "--cycles", "2", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    out = tmp_path / "experiment-mine"
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["learning", "passive", "reference"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "mine" and summary["claims"] == [] and summary["paper_exact"] is None
    assert "engines" not in summary and set(summary["stage_seconds"]) == {"convergence study", "mine", "figures"}
    text = (out / "summary.md").read_text()
    assert "Not graded" in text and "learner 2" in text
    assert "paper.json" not in text and "large uncertainty" not in text and "None" not in text


def test_a_missing_argument_or_file_of_campaign_plot_is_one_line(tmp_path):
    one_line_error(em_mes("campaign-plot", cwd=tmp_path), "em-mes campaign-plot: the following arguments are required: csv",
                   status=2)
    one_line_error(em_mes("campaign-plot", tmp_path / "nosuch.csv", cwd=tmp_path), "nosuch.csv: no such file", status=1)
