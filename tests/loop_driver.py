"""A deterministic closed loop of the two FMUs (plant first, then controller: Gauss-Seidel, as
tools/master.py runs it) for the controller's FMU-state tests, importable by the tests and
runnable as a separate process:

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

H = 1e-4
CYCLE_TIME = 0.05
STEPS = round(CYCLE_TIME / H)  # steps per cycle
CONTROLLER_PARAMETERS = {"cycle_time": CYCLE_TIME, "stroke": 5e-4 * CYCLE_TIME}
MEASURED = ("x", "v", "acc", "i")


class Loop:
    """The plant and the controller, each an fmpy FMU2Slave with its value references."""

    def __init__(self, plant, plant_vr: dict, controller, controller_vr: dict, controller_md):
        self.plant, self.controller = plant, controller
        self.controller_vr = controller_vr
        self.y_plant = [plant_vr[n] for n in MEASURED]
        self.y_controller = [controller_vr[n] for n in MEASURED]
        self.u_plant, self.u_controller = plant_vr["u"], controller_vr["u"]
        self.cycle_plant, self.cycle_controller = plant_vr["cycle"], controller_vr["cycle"]
        outputs = [v for v in controller_md.modelVariables if v.causality == "output"]
        self.out_real = [v.valueReference for v in outputs if v.type == "Real"]
        self.out_int = [v.valueReference for v in outputs if v.type == "Integer"]
        self.out_bool = [v.valueReference for v in outputs if v.type == "Boolean"]

    def initialize(self, **controller_parameters) -> None:
        """Both FMUs through Initialization Mode, exchanging the initial values there."""
        p, c = self.plant, self.controller
        params = {**CONTROLLER_PARAMETERS, **controller_parameters}
        for f in (p, c):
            f.setupExperiment(startTime=0.0)
            f.enterInitializationMode()
        for name, value in params.items():
            vr = self.controller_vr[name]
            if isinstance(value, bool):
                c.setBoolean([vr], [value])
            elif isinstance(value, int):
                c.setInteger([vr], [value])
            else:
                c.setReal([vr], [value])
        c.setReal(self.y_controller, p.getReal(self.y_plant))
        p.setReal([self.u_plant], c.getReal([self.u_controller]))
        p.exitInitializationMode()
        c.exitInitializationMode()
        p.setRealInputDerivatives([self.u_plant] * 2, [1, 2], c.getRealOutputDerivatives([self.u_controller] * 2, [1, 2]))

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
        boundary. Returns the controller's outputs (and u', u'') after every step."""
        p, c = self.plant, self.controller
        rows = []
        for k in range(k0, k1):
            t = k * H
            if (k + 1) % STEPS == 0:
                cycle = (k + 1) // STEPS
                p.setInteger([self.cycle_plant], [cycle])
                c.setInteger([self.cycle_controller], [cycle])
            p.doStep(t, H)
            c.setReal(self.y_controller, p.getReal(self.y_plant))
            c.doStep(t, H)
            row = self.row()
            p.setReal([self.u_plant], c.getReal([self.u_controller]))
            p.setRealInputDerivatives([self.u_plant] * 2, [1, 2], list(row[-2:]))
            rows.append(row)
        return rows

    def save(self) -> tuple:
        return self.plant.getFMUstate(), self.controller.getFMUstate()

    def restore(self, states: tuple) -> None:
        self.plant.setFMUstate(states[0])
        self.controller.setFMUstate(states[1])


def make_loop(plant, plant_md, controller, controller_md) -> Loop:
    vr = lambda md: {v.name: v.valueReference for v in md.modelVariables}
    return Loop(plant, vr(plant_md), controller, vr(controller_md), controller_md)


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
