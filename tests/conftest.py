"""Fixtures of the system tests: the packaged FMUs and FMU2Slave instances that record the log,
plus the checks of the FMI 2.0 error semantics that several test files share.

The tests drive dist/em_actuator.fmu (the plant) and dist/mes_controller.fmu (the learning
controller) with fmpy, as an importing tool would. The FMUs are built by the project's packager
when one is missing (tools/setup.sh normally builds them first).

Fixtures:
    fmu                          parametrised over both FMUs: an FmuFile (path, md, dir, zip)
    plant_fmu / plant_md / plant_dir / plant_zip                  the plant
    controller_fmu / controller_md / controller_dir / controller_zip   the controller
    make_slave, make_controller, make_instance (for `fmu`)        factories of Slave
    plant, twin                  initialized plants with default parameters at t = 0
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

ROOT = Path(__file__).resolve().parent.parent
PLANT_ID, CONTROLLER_ID, COUNTER_ID = "em_actuator", "mes_controller", "cycle_counter"
#: Every FMU of the project (the counter is the loop's cycle input for co-simulation engines).
MODEL_IDS = (PLANT_ID, CONTROLLER_ID, COUNTER_ID)
FMU_PATHS = {mid: ROOT / "dist" / f"{mid}.fmu" for mid in MODEL_IDS}
PLANT_FMU, CONTROLLER_FMU = FMU_PATHS[PLANT_ID], FMU_PATHS[CONTROLLER_ID]

# fmi2Status codes and fmi2StatusKind values (fmi2FunctionTypes.h).
OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
FMI2_DO_STEP_STATUS, FMI2_PENDING_STATUS, FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 0, 1, 2, 3

H = 1e-5  # the default communication step of both FMUs [s]


def build_fmus() -> None:
    """Run the packager (the same command as tools/setup.sh)."""
    subprocess.run(
        ["cargo", "run", "--release", "-q", "-p", "tools", "--bin", "fmu-pack", "--", "build"],
        cwd=ROOT,
        check=True,
    )


@dataclass
class FmuFile:
    """One packaged FMU as importers see it: the archive, its model description, its files."""

    id: str  # the modelIdentifier
    path: Path
    md: object  # fmpy's ModelDescription
    dir: Path  # unzipped once per session (FMU2Slave loads the binary from here)
    zip: zipfile.ZipFile

    @property
    def binary(self) -> str:
        return f"binaries/linux64/{self.id}.so"

    def __repr__(self) -> str:  # short test ids in failure reports
        return f"FmuFile({self.id})"


@pytest.fixture(scope="session")
def fmu_files(tmp_path_factory):
    """The FMUs, built by the packager if one is missing, opened and unzipped once."""
    if not all(p.exists() for p in FMU_PATHS.values()):
        build_fmus()
    files = {}
    for mid, path in FMU_PATHS.items():
        assert path.exists(), f"the packager did not write {path}"
        unzipped = Path(extract(str(path), unzipdir=str(tmp_path_factory.mktemp(mid))))
        files[mid] = FmuFile(mid, path, read_model_description(str(path)), unzipped, zipfile.ZipFile(path))
    yield files
    for f in files.values():
        f.zip.close()


@pytest.fixture(params=MODEL_IDS)
def fmu(request, fmu_files) -> FmuFile:
    """Each FMU in turn (the checks every FMU of the project must pass)."""
    return fmu_files[request.param]


# --- the plant ---------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def plant_file(fmu_files) -> FmuFile:
    return fmu_files[PLANT_ID]


@pytest.fixture(scope="session")
def plant_fmu(plant_file) -> Path:
    """Path to dist/em_actuator.fmu."""
    return plant_file.path


@pytest.fixture(scope="session")
def plant_md(plant_file):
    """fmpy's ModelDescription of the packaged plant."""
    return plant_file.md


@pytest.fixture(scope="session")
def plant_dir(plant_file) -> Path:
    return plant_file.dir


@pytest.fixture(scope="session")
def plant_zip(plant_file):
    return plant_file.zip


# --- the controller ----------------------------------------------------------------------------
@pytest.fixture(scope="session")
def controller_file(fmu_files) -> FmuFile:
    return fmu_files[CONTROLLER_ID]


@pytest.fixture(scope="session")
def controller_fmu(controller_file) -> Path:
    """Path to dist/mes_controller.fmu."""
    return controller_file.path


@pytest.fixture(scope="session")
def controller_md(controller_file):
    return controller_file.md


@pytest.fixture(scope="session")
def controller_dir(controller_file) -> Path:
    return controller_file.dir


@pytest.fixture(scope="session")
def controller_zip(controller_file):
    return controller_file.zip


# --- instances ---------------------------------------------------------------------------------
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
    md: object = None

    # --- the interface ------------------------------------------------------------------
    def variables(self, causality: str, type_: str | None = None) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality and (type_ is None or v.type == type_)]

    def start(self, name: str):
        v = next(v for v in self.md.modelVariables if v.name == name)
        return {"Real": float, "Integer": int, "Boolean": lambda s: s in (True, "true", "1", 1)}[v.type](v.start)

    @property
    def model_identifier(self) -> str:
        return self.md.coSimulation.modelIdentifier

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

    def boolean(self, name: str) -> bool:
        return bool(self.fmu.getBoolean([self.vr[name]])[0])

    def set_boolean(self, **values: bool) -> None:
        self.fmu.setBoolean([self.vr[n] for n in values], list(values.values()))

    def set(self, **values) -> None:
        """Set variables of any type by name (bool before int: bool is an int in Python)."""
        for name, value in values.items():
            if isinstance(value, bool):
                self.set_boolean(**{name: value})
            elif isinstance(value, int):
                self.set_integer(**{name: value})
            else:
                self.set_real(**{name: value})

    def outputs(self) -> tuple:
        """Every output (Real, Integer, Boolean), in model-description order: for bit-for-bit
        comparisons of two instances."""
        out = []
        for ty, get in (("Real", self.fmu.getReal), ("Integer", self.fmu.getInteger), ("Boolean", self.fmu.getBoolean)):
            names = self.variables("output", ty)
            if names:
                out.extend(get([self.vr[n] for n in names]))
        return tuple(out)

    def state(self) -> tuple[float, float, float]:
        """The plant's (x, v, i) after the last step."""
        return tuple(self.real("x", "v", "i"))

    # --- life cycle ---------------------------------------------------------------------
    def initialize(self, start_time: float = 0.0, stop_time: float | None = None, **values) -> None:
        """setupExperiment, set the given start values in Initialization Mode, exit it."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.fmu.enterInitializationMode()
        if values:
            self.set(**values)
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


def _factory(file: FmuFile, default_name: str):
    """Factory: make(guid=None, logging_on=True, name=..., instantiate=True) -> a Slave of `file`.

    Returns (make, made); the caller frees what is left in `made` at teardown. The callbacks
    structure and the Python logger are kept alive on the FMU2Slave object.
    """
    made: list[Slave] = []

    def make(guid: str | None = None, logging_on: bool = True, name: str = default_name, instantiate: bool = True) -> Slave:
        records: list[LogRecord] = []
        fmu = FMU2Slave(
            guid=file.md.guid if guid is None else guid,
            unzipDirectory=str(file.dir),
            modelIdentifier=file.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        slave = Slave(fmu, {v.name: v.valueReference for v in file.md.modelVariables}, records, md=file.md)
        fmu._test_callbacks = recording_callbacks(records)  # keep alive while the FMU lives
        made.append(slave)
        if instantiate:
            fmu.instantiate(callbacks=fmu._test_callbacks, loggingOn=logging_on)
        else:
            slave.freed = True  # nothing to free until the test instantiates it
        return slave

    return make, made


def _free_all(made: list[Slave]) -> None:
    for s in made:
        if not s.freed and getattr(s.fmu, "component", None):
            try:
                s.free()
            except Exception:
                pass


@pytest.fixture
def make_slave(plant_file):
    """Factory of plant instances: make_slave(guid=None, logging_on=True, name="plant",
    instantiate=True) -> an instantiated Slave. Instances not freed by the test are freed at
    teardown."""
    make, made = _factory(plant_file, "plant")
    yield make
    _free_all(made)


@pytest.fixture
def make_controller(controller_file):
    """Factory of controller instances, as make_slave."""
    make, made = _factory(controller_file, "controller")
    yield make
    _free_all(made)


@pytest.fixture
def make_instance(fmu):
    """Factory of instances of the parametrised `fmu`, as make_slave."""
    make, made = _factory(fmu, fmu.id)
    yield make
    _free_all(made)


@pytest.fixture
def plant(make_slave) -> Slave:
    """An initialized plant with default parameters at t = 0."""
    s = make_slave()
    s.initialize()
    return s


@pytest.fixture
def twin(make_slave) -> Slave:
    """A second default plant that never sees a bad call: what an untouched instance does."""
    s = make_slave(name="twin")
    s.initialize()
    return s


@pytest.fixture(scope="session")
def python() -> str:
    """The interpreter running the tests (the project's .venv under tools/run-tests.sh)."""
    return sys.executable


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a test that takes more than a few seconds")


# --- FMI 2.0 §2.1.3: refusals, the Error state and the recovery from it ------------------------
ERROR_STATE = "is not allowed in state Error"


def refused(s: Slave, call, *words, status: int = ERROR) -> str:
    """Run call(), expect FMICallException with `status` and a logged message of that status
    containing every word (a tuple of words: any one of them); return the message."""
    n = len(s.log)
    with pytest.raises(FMICallException) as e:
        call()
    assert e.value.status == status, e.value
    new = [r for r in s.log[n:] if r.status == status]
    assert new, f"nothing logged with status {status}; log:\n{s.messages()}"
    text = "\n".join(r.message for r in new)
    for w in words:
        alternatives = w if isinstance(w, tuple) else (w,)
        assert any(a in text for a in alternatives), f"{w!r} not in the logged message:\n{text}"
    category = {ERROR: "logStatusError", DISCARD: "logStatusDiscard"}[status]
    assert all(r.category == category for r in new), [(r.category, r.message) for r in new]
    return text


def probe_input(s: Slave) -> str:
    """A continuous Real input of the FMU (u of the plant, x of the controller; the cycle
    counter has no input: its first Real parameter, which the Error state refuses as well)."""
    return (s.variables("input", "Real") + s.variables("parameter", "Real"))[0]


def in_error_state(s: Slave, t: float = 0.0) -> None:
    """After a call that returned fmi2Error the instance is in the Error state (FMI 2.0 §2.1.3):
    a doStep that would otherwise be legal (at the current communication point t, a positive
    step) and a setReal of an input with its start value are refused, each with a message
    naming the call and the Error state; the getters still answer."""
    refused(s, lambda: s.fmu.doStep(t, H), f"fmi2DoStep {ERROR_STATE}")
    name = probe_input(s)
    refused(s, lambda: s.set_real(**{name: s.start(name)}), f"fmi2SetReal {ERROR_STATE}")
    value = s.real(name)  # fmi2GetReal is allowed in Error (the values are for debugging)
    assert isinstance(value, float)


def in_error_state_without_log(s: Slave, t: float = 0.0) -> None:
    """in_error_state by the status codes alone (an instance that has no logger)."""
    for call in (lambda: s.fmu.doStep(t, H), lambda: s.set_real(**{probe_input(s): s.start(probe_input(s))})):
        with pytest.raises(FMICallException) as e:
            call()
        assert e.value.status == ERROR, e.value


@contextmanager
def recovered(s: Slave, t: float = 0.0, logged: bool = True):
    """Save the FMU state, run the body (which must end with a call refused with fmi2Error),
    check that the instance is then in the Error state, and recover the way FMI 2.0 §2.1.3
    allows: fmi2SetFMUstate with the state saved before the bad call."""
    saved = s.fmu.getFMUstate()
    try:
        yield saved
        (in_error_state if logged else in_error_state_without_log)(s, t)
        s.fmu.setFMUstate(saved)
    finally:
        s.fmu.freeFMUstate(saved)


_EVENTS = itertools.count(1000)


def wobble(s: Slave, k: int) -> dict[str, float]:
    """Deterministic inputs for step k: every continuous Real input near its start value (the
    plant's u, which starts at 0 V, wobbles by 0.1 V)."""
    values = {}
    for name in s.variables("input", "Real"):
        start = s.start(name)
        scale = 1e-3 * abs(start) if start else 0.1
        values[name] = start + scale * math.sin(0.7 * k + 0.3)
    return values


def continues_like(s: Slave, twin: Slave, t: float, n: int = 6, h: float = H) -> float:
    """s (recovered) and twin (never touched by a bad call), both at communication point t,
    given the same inputs for n steps, with a cycle event in the middle, have bit-identical
    outputs after every step; return the time after them."""
    event = next(_EVENTS)
    for k in range(n):
        for f in (s, twin):
            f.set_real(**wobble(f, k))
            if k == n // 2 and "cycle" in f.variables("input", "Integer"):
                f.set_integer(cycle=event)
            f.fmu.doStep(t, h)
        t += h
        assert s.outputs() == twin.outputs(), f"step {k} after the recovery differs from the untouched instance"
    return t
