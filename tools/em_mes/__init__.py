"""em_mes: the Python side of the electromagnetic-actuator / multi-parametric extremum seeking
co-simulation project. The fmpy master and its loop, the paper's experiment, the SSP files of
the loop, the robustness campaign on Dask, the learner benchmark and its peers.

    from em_mes import Scenario, run
    result = run(Scenario.load("scenarios/paper.json"))

Command line: `em-mes COMMAND ...` or `python -m em_mes COMMAND ...` (`em-mes --help`).
"""

from .fmu import Fmu, Fmu3, FmuCallError, StrictViolation, open_fmu
from .loop import CycleRow, Hook, Loop, Recorder
from .master import Result, run
from .scenario import Scenario

__all__ = ["Fmu", "Fmu3", "open_fmu", "FmuCallError", "StrictViolation", "CycleRow", "Hook", "Loop", "Recorder", "Result", "run", "Scenario"]
__version__ = "0.1.0"
