"""The Python side as a package: `pip install tools/` into a virtualenv of its own outside the
checkout, then its console script runs one cycle of the paper's scenario against the built
FMUs, with the same result as the package in the project's own environment.

The new virtualenv sees the project environment's third-party packages (a .pth line naming its
site-packages, not a site directory: the project's editable em_mes hook stays out), so pip
resolves the package's declared dependencies against those instead of downloading and unpacking
numpy, lxml and fmpy again, and it is made without a pip of its own (the project's pip installs
into it with --python). Measured on this machine: the virtualenv with its pip took 4.6 s and
the install 9.6 s before; the whole test takes 5.5 s. What is installed, the package
and its console script, is the new environment's own. What this no longer shows is that the
declared dependencies alone suffice in an empty environment (an import the package makes but
does not declare would be found in the project's); it checks that pip resolved the declared one,
fmpy, which brings numpy and lxml."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from em_mes import master, paths
from em_mes.scenario import Scenario

ROOT = Path(__file__).resolve().parent.parent


def test_pip_install_and_the_console_script_run_a_cycle(tmp_path, plant_fmu, controller_fmu):
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300)
    py = venv / "bin" / "python"
    purelib = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = Path(subprocess.run([str(py), "-c", purelib], capture_output=True, text=True, check=True).stdout.strip())
    ours = subprocess.run([sys.executable, "-c", purelib], capture_output=True, text=True, check=True).stdout.strip()
    (site / "project_environment.pth").write_text(ours + "\n")
    # A copy of the package's sources (setuptools builds in the source tree).
    src = tmp_path / "src"
    shutil.copytree(ROOT / "tools" / "em_mes", src / "em_mes", ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / "tools" / f, src / f)
    # --no-compile as tools/setup.sh: Python compiles what it imports.
    install = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--disable-pip-version-check",
                              "-q", "--no-compile", str(src)],
                             capture_output=True, text=True, timeout=900)
    assert install.returncode == 0, install.stdout + install.stderr
    # Installed, not linked to the checkout: it knows nothing of dist/ until told.
    where = subprocess.run([str(py), "-c", "import em_mes, em_mes.paths as p; print(em_mes.__file__); print(p.ROOT)"],
                           capture_output=True, text=True, cwd=tmp_path, check=True).stdout.split()
    assert str(venv) in where[0] and where[1] == "None", where
    fmus = tmp_path / "fmus"
    fmus.mkdir()
    for f in (plant_fmu, controller_fmu):
        (fmus / Path(f).name).write_bytes(Path(f).read_bytes())
    out = tmp_path / "out"
    args = [str(ROOT / "scenarios" / "paper.json"), "--cycles", "1", "--step-size", "1e-4", "--quiet", "--out", str(out)]
    missing = subprocess.run([str(venv / "bin" / "em-mes"), "run", *args], capture_output=True, text=True, cwd=tmp_path)
    assert missing.returncode != 0 and "--fmus" in missing.stderr, missing.stderr[-500:]
    run = subprocess.run([str(venv / "bin" / "em-mes"), "run", *args, "--fmus", str(fmus)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "cycle 1: Q = " in run.stdout
    # The same cycle through the package of the project's environment.
    sc = Scenario.load(ROOT / "scenarios" / "paper.json").with_(cycles=1, step_size=1e-4)
    master.run(sc, plant_fmu, controller_fmu, progress=False, out_dir=tmp_path / "here")
    assert (out / "cycles.csv").read_bytes() == (tmp_path / "here" / "cycles.csv").read_bytes()
    # The declared dependency is the installed package's metadata, resolved by pip.
    requires = subprocess.run([str(py), "-c", "import importlib.metadata as m; print(m.requires('em-mes'))"],
                              capture_output=True, text=True, check=True).stdout
    assert "fmpy" in requires, requires
    # python -m em_mes is the same command.
    help_ = subprocess.run([str(py), "-m", "em_mes", "--help"], capture_output=True, text=True, check=True)
    assert "em-mes run" in help_.stdout


def test_the_package_finds_the_checkouts_fmus_when_installed_editable():
    assert paths.ROOT == ROOT
    assert paths.plant_fmu() == ROOT / "dist" / "em_actuator.fmu"
