"""Illegal calls and bad arguments: each is refused with fmi2Error (fmi2Discard where the
physics ends), the logger gets a message naming the call or the variable, and the process
and the instance survive (the test goes on using or freeing the instance)."""

from __future__ import annotations

import ctypes
import json
import math
import subprocess

import pytest
from fmpy.fmi1 import FMICallException

from conftest import COMPONENT_ENVIRONMENT, DISCARD, ERROR, FMI2_TERMINATED, H


def refused(s, call, *words, status=ERROR):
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


def still_steps(s, t):
    """The instance still works: one more step and a read."""
    s.fmu.doStep(t, H)
    x, v, i = s.state()
    assert all(math.isfinite(q) for q in (x, v, i))
    return t + H


def test_wrong_guid(make_slave, plant_md):
    """fmi2Instantiate returns NULL (no status to raise): fmpy raises, the reason is logged."""
    s = make_slave(guid="{00000000-0000-0000-0000-000000000000}", instantiate=False)
    with pytest.raises(Exception, match="instantiate"):
        s.fmu.instantiate(callbacks=s.fmu._test_callbacks, loggingOn=True)
    assert s.fmu.component is None
    text = "\n".join(r.message for r in s.errors())
    assert "fmi2Instantiate" in text and "GUID" in text and "00000000-0000" in text, s.messages()
    assert plant_md.guid in text
    # The process survives: the right GUID works afterwards.
    ok = make_slave()
    ok.initialize()
    still_steps(ok, 0.0)


def test_get_real_unknown_value_reference(plant):
    refused(plant, lambda: plant.fmu.getReal([999]), "fmi2GetReal", "999")
    refused(plant, lambda: plant.fmu.getReal([plant.vr["x"], 4242]), "4242")
    refused(plant, lambda: plant.fmu.getReal([plant.vr["resets"]]), "fmi2GetReal", "resets")  # an Integer
    still_steps(plant, 0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_set_real_non_finite_u(plant, bad):
    refused(plant, lambda: plant.set_real(u=bad), "fmi2SetReal", "'u'", "not finite")
    # Nothing was changed, so reading is still allowed and u keeps its value.
    assert plant.real("u") == 0.0
    still_steps(plant, 0.0)


def test_set_real_input_derivative_non_finite(plant):
    refused(plant, lambda: plant.fmu.setRealInputDerivatives([plant.vr["u"]], [1], [math.nan]), "fmi2SetRealInputDerivatives", "'u'")
    refused(plant, lambda: plant.fmu.setRealInputDerivatives([plant.vr["u"]], [3], [1.0]), "order 3")
    refused(plant, lambda: plant.fmu.setRealInputDerivatives([plant.vr["x"]], [1], [1.0]), "'x'")
    still_steps(plant, 0.0)


@pytest.mark.parametrize("name", ["mass", "spring_stiffness", "x_start", "max_substep"])
def test_set_fixed_parameter_after_initialization(plant, name):
    refused(plant, lambda: plant.set_real(**{name: 1.0}), "fmi2SetReal", f"'{name}'", "StepComplete")
    still_steps(plant, 0.0)


def test_set_outputs_and_calculated_parameters(plant):
    refused(plant, lambda: plant.set_real(x=0.0), "fmi2SetReal", "'x'")
    refused(plant, lambda: plant.set_real(i_start=1.0), "fmi2SetReal", "'i_start'")
    refused(plant, lambda: plant.set_integer(resets=3), "fmi2SetInteger", "'resets'")
    still_steps(plant, 0.0)


def test_parameter_outside_its_range_before_initialization(make_slave):
    s = make_slave()
    refused(s, lambda: s.set_real(mass=-1.0), "fmi2SetReal", "'mass'", "-1")
    s.initialize()
    still_steps(s, 0.0)


@pytest.mark.parametrize("h", [0.0, -1e-5, math.nan, math.inf])
def test_do_step_with_non_positive_step(plant, h):
    refused(plant, lambda: plant.fmu.doStep(0.0, h), "fmi2DoStep", "communicationStepSize")
    still_steps(plant, 0.0)


@pytest.mark.parametrize("tc", [1e-3, -1e-5, 0.5 * H])
def test_do_step_that_does_not_continue_the_last_step(plant, tc):
    t = still_steps(plant, 0.0)
    refused(plant, lambda: plant.fmu.doStep(t + tc, H), "fmi2DoStep", "currentCommunicationPoint", "does not continue")
    still_steps(plant, t)


def test_get_after_set_without_do_step(plant):
    plant.set_real(u=1.0)
    refused(plant, lambda: plant.real("x"), "fmi2GetReal", "fmi2SetXXX", "fmi2DoStep")
    plant.set_integer(cycle=1)
    refused(plant, lambda: plant.integer("resets"), "fmi2GetInteger")
    t = still_steps(plant, 0.0)  # a step makes reading legal again
    assert plant.integer("resets") == 1
    still_steps(plant, t)


def test_do_step_in_instantiated_state(make_slave):
    s = make_slave()
    refused(s, lambda: s.fmu.doStep(0.0, H), "fmi2DoStep", "Instantiated")
    refused(s, lambda: s.real("x"), ("fmi2GetReal", "fmi2GetXXX"), "Instantiated")  # no get before initialization
    s.initialize()
    still_steps(s, 0.0)


def test_do_step_in_initialization_mode(make_slave):
    s = make_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    refused(s, lambda: s.fmu.doStep(0.0, H), "fmi2DoStep", "InitializationMode")
    refused(s, lambda: s.fmu.setupExperiment(startTime=0.0), "fmi2SetupExperiment", "InitializationMode")
    s.fmu.exitInitializationMode()
    still_steps(s, 0.0)


def test_calls_after_terminate(plant):
    t = still_steps(plant, 0.0)
    plant.fmu.terminate()
    refused(plant, lambda: plant.fmu.doStep(t, H), "fmi2DoStep", "Terminated")
    refused(plant, lambda: plant.set_real(u=1.0), ("fmi2SetReal", "fmi2SetXXX"), "Terminated")
    refused(plant, lambda: plant.fmu.terminate(), "fmi2Terminate", "Terminated")
    # Reading the final values is still allowed, and freeing works.
    assert math.isfinite(plant.real("x"))
    plant.free()


def test_step_past_stop_time(make_slave):
    s = make_slave()
    s.initialize(stop_time=2 * H)
    t = still_steps(s, 0.0)
    t = still_steps(s, t)
    refused(s, lambda: s.fmu.doStep(t, H), "fmi2DoStep", "stopTime")
    s.fmu.terminate()


def test_gap_closing_is_a_discard_with_terminated(make_slave):
    """1 kV on the coil pulls the armature onto the magnet within a fraction of a millisecond:
    fmi2DoStep returns fmi2Discard, the state stays at the step start and
    fmi2GetBooleanStatus(fmi2Terminated) is true."""
    s = make_slave()
    s.initialize(u=1000.0)
    t = 0.0
    before = None
    n = len(s.log)
    with pytest.raises(FMICallException) as e:
        for _ in range(1000):
            before = s.state()
            s.fmu.doStep(t, H)
            t += H
    assert e.value.status == DISCARD
    assert t < 1e-3
    discards = [r for r in s.log[n:] if r.status == DISCARD]
    assert discards and discards[0].category == "logStatusDiscard", s.messages()
    assert "fmi2DoStep" in discards[0].message and "gap" in discards[0].message
    assert s.fmu.getBooleanStatus(FMI2_TERMINATED) is True
    assert s.fmu.getRealStatus(2) == pytest.approx(t)  # fmi2LastSuccessfulTime: the failed step's start
    assert s.state() == before  # the state of the step start
    # stepFailed: no more steps; terminate and free work.
    refused(s, lambda: s.fmu.doStep(t, H), "fmi2DoStep", "StepFailed")
    s.fmu.terminate()
    s.free()


def test_gap_closing_from_a_large_start_current(make_slave):
    """Starting 1 µm from the pole (x_start = -39 µm with coil_b = 40 µm) and moving toward it,
    the armature hits the magnet in the first steps."""
    s = make_slave()
    s.initialize(x_start=-3.9e-5, v_start=-0.5)
    with pytest.raises(FMICallException) as e:
        t = 0.0
        for _ in range(100):
            s.fmu.doStep(t, H)
            t += H
    assert e.value.status == DISCARD
    assert s.fmu.getBooleanStatus(FMI2_TERMINATED)
    assert any("gap" in r.message for r in s.errors(DISCARD)), s.messages()
    s.free()


def test_set_debug_logging_unknown_category(plant):
    refused(plant, lambda: plant.fmu.setDebugLogging(True, ["logNoSuchThing"]), "fmi2SetDebugLogging", "logNoSuchThing")
    plant.fmu.setDebugLogging(True, ["logEvents", "logStatusError"])  # declared ones are fine
    still_steps(plant, 0.0)


def test_unsupported_functions_are_errors_not_crashes(plant):
    refused(plant, lambda: plant.fmu.getRealOutputDerivatives([plant.vr["x"]], [1]), "fmi2GetRealOutputDerivatives")
    refused(plant, lambda: plant.fmu.getDirectionalDerivative([plant.vr["x"]], [plant.vr["u"]], [1.0]), "fmi2GetDirectionalDerivative")
    refused(plant, lambda: plant.fmu.cancelStep(), "fmi2CancelStep")
    refused(plant, lambda: plant.fmu.getStatus(0), "fmi2GetStatus")
    still_steps(plant, 0.0)


def test_errors_are_logged_even_with_logging_off(make_slave):
    s = make_slave(logging_on=False)
    s.initialize()
    refused(s, lambda: s.fmu.getReal([999]), "999")
    still_steps(s, 0.0)


def test_initialization_with_impossible_parameters(make_slave):
    """x_start beyond the spring's rest position: no current can balance the spring."""
    s = make_slave()
    s.fmu.setupExperiment(startTime=0.0)
    s.fmu.enterInitializationMode()
    s.set_real(x_start=9e-3)
    refused(s, lambda: s.fmu.exitInitializationMode(), "i_start", "x_start")
    s.fmu.reset()
    s.initialize()
    still_steps(s, 0.0)


def test_rejected_set_changes_nothing(plant):
    """A setReal with one bad element is refused whole: u keeps its value and, since nothing
    was set, reading stays legal."""
    refused(plant, lambda: plant.fmu.setReal([plant.vr["u"], plant.vr["mass"]], [1.0, 1.0]), "'mass'")
    assert plant.real("u") == 0.0
    still_steps(plant, 0.0)


def test_null_pointers_are_errors(plant):
    out = (ctypes.c_double * 1)()
    n = len(plant.log)
    with pytest.raises(FMICallException) as e:
        plant.fmu.fmi2GetReal(plant.fmu.component, None, 1, out)
    assert e.value.status == ERROR
    assert any("null pointer" in r.message and "fmi2GetReal" in r.message for r in plant.log[n:]), plant.messages()
    # A NULL component is refused too (nothing to log to).
    with pytest.raises(FMICallException) as e:
        plant.fmu.fmi2DoStep(None, 0.0, H, 1)
    assert e.value.status == ERROR
    still_steps(plant, 0.0)


def test_model_exchange_is_refused(make_slave, plant_md):
    """The FMU is Co-Simulation only: fmi2Instantiate(fmuType = fmi2ModelExchange) returns NULL."""
    s = make_slave(instantiate=False)
    comp = s.fmu.fmi2Instantiate(b"me", 0, plant_md.guid.encode(), b"file:///tmp", ctypes.byref(s.fmu._test_callbacks), 0, 1)
    assert not comp
    assert any("fmuType" in r.message for r in s.errors()), s.messages()


def test_log_message_escapes_printf_and_hash(plant):
    """The logger's message is a printf format string and '#' is FMI's escape character: a
    category name with '%' and '#' arrives escaped as '%%' and '##'."""
    name = "bad%s%n#cat"
    refused(plant, lambda: plant.fmu.setDebugLogging(True, [name]), name)
    raw = plant.errors()[-1].raw
    assert "bad%%s%%n##cat" in raw, raw


def test_log_message_through_fmpys_printf_proxy(plant_dir, plant_md, python, tmp_path):
    """The same through fmpy's default logger, which formats the message with vsnprintf in C:
    an unescaped '%n' would crash the process."""
    script = tmp_path / "proxy.py"
    script.write_text(
        "import sys\n"
        "from fmpy.fmi2 import FMU2Slave\n"
        f"f = FMU2Slave(guid={plant_md.guid!r}, unzipDirectory={str(plant_dir)!r}, modelIdentifier='em_actuator', instanceName='proxy')\n"
        "f.instantiate(loggingOn=True)\n"
        "try:\n"
        "    f.setDebugLogging(True, ['bad%s%n#cat'])\n"
        "except Exception as e:\n"
        "    print('refused:', e)\n"
        "f.freeInstance()\n"
        "print('survived')\n"
    )
    r = subprocess.run([python, str(script)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "bad%s%n##cat" in r.stdout or "bad%s%n#cat" in r.stdout, r.stdout
    assert "refused:" in r.stdout and "survived" in r.stdout


def test_logger_gets_instance_name_and_component_environment(make_slave):
    s = make_slave(name="my_plant")
    s.initialize()
    with pytest.raises(FMICallException):
        s.fmu.getReal([999])
    r = s.errors()[-1]
    assert r.instance_name == "my_plant"
    assert r.env == COMPONENT_ENVIRONMENT


def test_deserializing_a_state_of_another_guid_is_an_error(plant):
    state = plant.fmu.getFMUstate()
    data = json.loads(plant.fmu.serializeFMUstate(state))
    plant.fmu.freeFMUstate(state)
    data["guid"] = "{00000000-0000-0000-0000-000000000000}"
    refused(plant, lambda: plant.fmu.deSerializeFMUstate(json.dumps(data).encode()), "fmi2DeSerializeFMUstate", "not by this FMU")
    still_steps(plant, 0.0)


def test_no_logger_callback(make_slave):
    """A master may pass no logger: refusals still return their status, nothing crashes."""
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE

    s = make_slave(instantiate=False)
    cb = s.fmu._test_callbacks
    cb.logger = fmi2CallbackLoggerTYPE()  # NULL
    s.fmu.instantiate(callbacks=cb, loggingOn=True)
    s.freed = False
    s.initialize()
    with pytest.raises(FMICallException) as e:
        s.fmu.getReal([999])
    assert e.value.status == ERROR
    s.set_integer(cycle=1)  # an event message with nowhere to go
    still_steps(s, 0.0)
    assert s.log == []
