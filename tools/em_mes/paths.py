"""Where the FMUs are: `--fmus DIR` (or explicit paths) first, then the environment variable
EM_MES_FMUS, then the dist/ directory of the checkout this package was installed from (an
editable install inside the repository). The FMI 3.0 FMUs (fmi=3) are in that directory's fmi3/
(dist/fmi3/, as fmu-pack builds them) unless --fmus names their directory."""

from __future__ import annotations

import os
from pathlib import Path

PLANT_ID, CONTROLLER_ID, COUNTER_ID = "em_actuator", "mes_controller", "cycle_counter"

#: The checkout's root when the package runs from it (tools/em_mes/ -> the repository), else None.
_here = Path(__file__).resolve().parent.parent.parent
ROOT = _here if (_here / "Cargo.toml").exists() and (_here / "tools" / "em_mes").is_dir() else None


def fmu_dir(directory=None, fmi: int = 2) -> Path:
    """The directory holding em_actuator.fmu and mes_controller.fmu (of FMI version `fmi`)."""
    if fmi not in (2, 3):
        raise ValueError(f"FMI version {fmi!r} is not 2 or 3")
    if directory is not None:
        return Path(directory)
    sub = "fmi3" if fmi == 3 else ""
    env = os.environ.get("EM_MES_FMUS")
    if env:
        return Path(env) / sub
    if ROOT is not None:
        return ROOT / "dist" / sub
    raise FileNotFoundError(
        "where are the FMUs? pass --fmus DIR (or the paths of both .fmu files), or set EM_MES_FMUS"
    )


def plant_fmu(directory=None, fmi: int = 2) -> Path:
    return fmu_dir(directory, fmi) / f"{PLANT_ID}.fmu"


def controller_fmu(directory=None, fmi: int = 2) -> Path:
    return fmu_dir(directory, fmi) / f"{CONTROLLER_ID}.fmu"


def counter_fmu(directory=None, fmi: int = 2) -> Path:
    """The cycle counter (the engines' SSP feeds the others' cycle input from it)."""
    return fmu_dir(directory, fmi) / f"{COUNTER_ID}.fmu"


def results_dir() -> Path:
    """Default output root of every command: the directory it runs in (never the checkout's
    results/, which only the main job writes, with --out results)."""
    return Path.cwd()
