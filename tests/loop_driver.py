"""A deterministic closed loop of the two FMUs on the project's loop (em_mes.loop) for the
controller's FMU-state tests, importable by the tests and runnable as a separate process:

    python loop_driver.py PLANT_DIR CONTROLLER_DIR PLANT_STATE CONTROLLER_STATE K0 K1

restores the serialized FMU states in PLANT_STATE and CONTROLLER_STATE into fresh instances
(only instantiated), drives steps K0..K1 and prints every controller output and u's
derivatives as JSON with floats in hex, so that the parent can compare them bit for bit.

The run is short: h = 1e-4 s and cycles of CYCLE_TIME = 0.05 s (500 steps) with the stroke
scaled by the same factor as the cycle time (5e-4 m in 1 s -> 2.5e-5 m in 0.05 s). With the
learning on, the safeguard refuses the first two cycles' candidates and accepts the third's.
"""

from __future__ import annotations

import json
import sys

from em_mes.fmu import Fmu
from em_mes.loop import Loop as CoupledLoop

H = 1e-4
CYCLE_TIME = 0.05
STEPS = round(CYCLE_TIME / H)  # steps per cycle
CONTROLLER_PARAMETERS = {"cycle_time": CYCLE_TIME, "stroke": 5e-4 * CYCLE_TIME}


class Loop:
    """The plant and the controller (fmpy FMU2Slave instances) on em_mes's loop, recording the
    controller's outputs after every step."""

    def __init__(self, plant, plant_md, controller, controller_md):
        self.plant, self.controller = plant, controller
        self.p = Fmu.attach(plant, plant_md, "plant")
        self.c = Fmu.attach(controller, controller_md, "controller")
        outputs = [v for v in controller_md.modelVariables if v.causality == "output"]
        self.out_real = [v.valueReference for v in outputs if v.type == "Real"]
        self.out_int = [v.valueReference for v in outputs if v.type == "Integer"]
        self.out_bool = [v.valueReference for v in outputs if v.type == "Boolean"]
        self.u_controller = next(v.valueReference for v in controller_md.modelVariables if v.name == "u")
        self.loop = None

    def initialize(self, **controller_parameters) -> None:
        """Both FMUs through Initialization Mode, exchanging the initial values there."""
        params = {**CONTROLLER_PARAMETERS, **controller_parameters}
        self.loop = CoupledLoop.initialize(self.p, self.c, {}, params, H)

    def attach(self, k: int) -> None:
        """Drive restored instances from step k on."""
        self.loop = CoupledLoop(self.p, self.c, H, CYCLE_TIME, k=k, cycle=k // STEPS)

    def row(self) -> tuple:
        c = self.controller
        return (
            tuple(c.getReal(self.out_real))
            + tuple(c.getInteger(self.out_int))
            + tuple(bool(b) for b in c.getBoolean(self.out_bool))
            + tuple(c.getRealOutputDerivatives([self.u_controller] * 2, [1, 2]))
        )

    def drive(self, k0: int, k1: int) -> list[tuple]:
        """Steps k0..k1-1 from time k0*H; step k carries the cycle event when it ends at a cycle
        boundary. Returns the controller's outputs (and u', u'') after every step. The loop's
        exchange sets the plant's inputs after the controller's outputs are read: the row is
        read in between, as a Gauss-Seidel master may."""
        if self.loop is None or self.loop.k != k0:
            self.attach(k0)  # restored instances: the loop's clock follows the step index
        loop = self.loop
        rows = []
        for k in range(k0, k1):
            event = (k + 1) // STEPS if (k + 1) % STEPS == 0 else None
            loop.step(event)
            rows.append(self.row())
        loop.cycle = k1 // STEPS
        return rows

    def save(self) -> tuple:
        return self.plant.getFMUstate(), self.controller.getFMUstate()

    def restore(self, states: tuple) -> None:
        self.plant.setFMUstate(states[0])
        self.controller.setFMUstate(states[1])
        self.loop = None


def make_loop(plant, plant_md, controller, controller_md) -> Loop:
    return Loop(plant, plant_md, controller, controller_md)


def encode(rows: list[tuple]) -> str:
    return json.dumps([[x.hex() if isinstance(x, float) else x for x in r] for r in rows])


def decode(text: str) -> list[tuple]:
    return [tuple(float.fromhex(x) if isinstance(x, str) else x for x in r) for r in json.loads(text)]


def main(argv: list[str]) -> int:
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    plant_dir, controller_dir, plant_state, controller_state, k0, k1 = argv[1:7]
    slaves, mds = [], []
    for d, name in ((plant_dir, "other_plant"), (controller_dir, "other_controller")):
        md = read_model_description(d)
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        f.instantiate()
        slaves.append(f)
        mds.append(md)
    loop = make_loop(slaves[0], mds[0], slaves[1], mds[1])
    for f, path in zip(slaves, (plant_state, controller_state)):
        with open(path, "rb") as fh:
            state = f.deSerializeFMUstate(fh.read())
        f.setFMUstate(state)
        f.freeFMUstate(state)
    rows = loop.drive(int(k0), int(k1))
    for f in slaves:
        f.terminate()
        f.freeInstance()
    print(encode(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
