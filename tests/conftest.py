"""Fixtures of the system tests: the packaged FMU and FMU2Slave instances that record the log.

The tests drive dist/em_actuator.fmu with fmpy, as an importing tool would. The FMU is built
by the project's packager when it is missing (tools/setup.sh normally builds it first).
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

ROOT = Path(__file__).resolve().parent.parent
PLANT_FMU = ROOT / "dist" / "em_actuator.fmu"

# fmi2Status codes and fmi2StatusKind values (fmi2FunctionTypes.h).
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
FMI2_TERMINATED = 3
FMI2_LAST_SUCCESSFUL_TIME = 2

H = 1e-5  # the default communication step of the plant [s]


def build_fmus() -> None:
    """Run the packager (the same command as tools/setup.sh)."""
    subprocess.run(
        ["cargo", "run", "--release", "-q", "-p", "tools", "--bin", "fmu-pack", "--", "build"],
        cwd=ROOT,
        check=True,
    )


@pytest.fixture(scope="session")
def plant_fmu() -> Path:
    """Path to dist/em_actuator.fmu, built by the packager if it is missing."""
    if not PLANT_FMU.exists():
        build_fmus()
    assert PLANT_FMU.exists(), f"the packager did not write {PLANT_FMU}"
    return PLANT_FMU


@pytest.fixture(scope="session")
def plant_md(plant_fmu):
    """fmpy's ModelDescription of the packaged plant."""
    return read_model_description(str(plant_fmu))


@pytest.fixture(scope="session")
def plant_dir(plant_fmu, tmp_path_factory) -> Path:
    """The FMU unzipped once per session (FMU2Slave loads the binary from here)."""
    return Path(extract(str(plant_fmu), unzipdir=str(tmp_path_factory.mktemp("em_actuator"))))


@pytest.fixture(scope="session")
def plant_zip(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as z:
        yield z


@dataclass
class LogRecord:
    status: int
    category: str
    message: str  # as a user reads it: the FMI escapes %% and ## undone
    raw: str = ""  # the format string the FMU passed
    instance_name: str = ""
    env: int | None = None  # the componentEnvironment pointer passed back


@dataclass
class Slave:
    """An FMU2Slave plus what its logger received and name-based get/set helpers."""

    fmu: FMU2Slave
    vr: dict[str, int]
    log: list[LogRecord] = field(default_factory=list)
    freed: bool = False

    # --- values by name -----------------------------------------------------------------
    def real(self, *names: str) -> list[float] | float:
        values = self.fmu.getReal([self.vr[n] for n in names])
        return values[0] if len(names) == 1 else values

    def set_real(self, **values: float) -> None:
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def integer(self, name: str) -> int:
        return self.fmu.getInteger([self.vr[name]])[0]

    def set_integer(self, **values: int) -> None:
        self.fmu.setInteger([self.vr[n] for n in values], list(values.values()))

    def state(self) -> tuple[float, float, float]:
        """(x, v, i) after the last step."""
        return tuple(self.real("x", "v", "i"))

    # --- life cycle ---------------------------------------------------------------------
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None, **values: float) -> None:
        """setupExperiment, set the given Real start values in Initialization Mode, exit it."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.fmu.enterInitializationMode()
        if values:
            self.set_real(**values)
        self.fmu.exitInitializationMode()

    def free(self) -> None:
        if not self.freed:
            self.freed = True
            self.fmu.freeInstance()

    # --- log ----------------------------------------------------------------------------
    def errors(self, status: int = ERROR) -> list[LogRecord]:
        return [r for r in self.log if r.status == status]

    def messages(self) -> str:
        return "\n".join(f"[{r.status}|{r.category}] {r.message}" for r in self.log)


def unescape(message: str) -> str:
    """The logger's message is a printf format string in which '#' is FMI's escape character:
    the FMU writes a literal '%' as '%%' and a literal '#' as '##'."""
    return message.replace("%%", "%").replace("##", "#")


COMPONENT_ENVIRONMENT = 0x5EED  # a recognisable fake pointer: the FMU must pass it back unchanged


def recording_callbacks(records: list[LogRecord]) -> fmi2CallbackFunctions:
    """fmi2CallbackFunctions whose logger appends (status, category, message) to `records`.

    fmpy's native logger proxy (fmpy.logging.addLoggerProxy) is deliberately not used: it keeps
    ONE logger per process in a C global, so registering a test's logger would redirect the
    messages of every other FMU2Slave (and of simulate_fmu) to it, and call it after it has
    been garbage collected. The FMU passes no printf arguments, so the unformatted message,
    with its escapes undone, is the text.
    """
    from fmpy.fmi2 import calloc, free  # the C allocator functions fmpy uses itself

    def logger(env, instance_name, status, category, message):
        raw = message.decode("utf-8", "replace") if message else ""
        records.append(
            LogRecord(
                int(status),
                category.decode("utf-8", "replace") if category else "",
                unescape(raw),
                raw,
                instance_name.decode("utf-8", "replace") if instance_name else "",
                env,
            )
        )

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.stepFinished = fmi2StepFinishedTYPE()
    cb.componentEnvironment = COMPONENT_ENVIRONMENT
    return cb


@pytest.fixture
def make_slave(plant_md, plant_dir):
    """Factory: make_slave(guid=None, logging_on=True, name=...) -> an instantiated Slave.

    Instances not freed by the test are freed at teardown. The callbacks structure and the
    Python logger are kept alive on the FMU2Slave object.
    """
    made: list[Slave] = []

    def make(guid: str | None = None, logging_on: bool = True, name: str = "plant", instantiate: bool = True) -> Slave:
        records: list[LogRecord] = []
        fmu = FMU2Slave(
            guid=plant_md.guid if guid is None else guid,
            unzipDirectory=str(plant_dir),
            modelIdentifier=plant_md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        slave = Slave(fmu, {v.name: v.valueReference for v in plant_md.modelVariables}, records)
        fmu._test_callbacks = recording_callbacks(records)  # keep alive while the FMU lives
        made.append(slave)
        if instantiate:
            fmu.instantiate(callbacks=fmu._test_callbacks, loggingOn=logging_on)
        else:
            slave.freed = True  # nothing to free until the test instantiates it
        return slave

    yield make
    for s in made:
        if not s.freed and getattr(s.fmu, "component", None):
            try:
                s.free()
            except Exception:
                pass


@pytest.fixture
def plant(make_slave) -> Slave:
    """An initialized plant with default parameters at t = 0."""
    s = make_slave()
    s.initialize()
    return s


@pytest.fixture(scope="session")
def python() -> str:
    """The interpreter running the tests (the project's .venv under tools/run-tests.sh)."""
    return sys.executable


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a test that takes more than a few seconds")
