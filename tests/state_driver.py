"""A deterministic master loop for the FMU-state tests, importable by the tests and runnable as
a separate process:

    python state_driver.py FMU_DIR GUID STATE_FILE K0 K1

restores the serialized FMU state in STATE_FILE into a fresh instance (one that is only
instantiated), drives steps K0..K1 and prints the outputs as JSON with floats in hex, so that
the parent can compare them bit for bit.
"""

from __future__ import annotations

import json
import math
import sys

H = 1e-5
U_EQ = 6.0 * 0.649562790022503  # about the holding voltage at x_start = 0.01 mm


def inputs(k: int) -> tuple[float, float, int]:
    """(u, du/dt, cycle) for step k: a voltage wobbling around the holding voltage with its
    exact derivative, and a cycle reset at steps 30 and 75."""
    w = 2.0 * math.pi * 2e3
    t = k * H
    u = U_EQ + 0.3 * math.sin(w * t)
    du = 0.3 * w * math.cos(w * t)
    cycle = (k >= 30) + (k >= 75)
    return u, du, int(cycle)


def drive(fmu, vr: dict[str, int], k0: int, k1: int) -> list[tuple]:
    """Steps k0..k1-1 from time k0*H: set inputs, doStep, read outputs (never get after set)."""
    out_r = [vr[n] for n in ("x", "v", "acc", "i", "magnetic_force")]
    out_i = [vr["resets"]]
    rows = []
    for k in range(k0, k1):
        u, du, cycle = inputs(k)
        fmu.setReal([vr["u"]], [u])
        fmu.setRealInputDerivatives([vr["u"]], [1], [du])
        fmu.setInteger([vr["cycle"]], [cycle])
        fmu.doStep(k * H, H)
        rows.append(tuple(fmu.getReal(out_r)) + tuple(fmu.getInteger(out_i)))
    return rows


def encode(rows: list[tuple]) -> str:
    return json.dumps([[float(x).hex() if isinstance(x, float) else x for x in r] for r in rows])


def decode(text: str) -> list[tuple]:
    return [tuple(float.fromhex(x) if isinstance(x, str) else x for x in r) for r in json.loads(text)]


def main(argv: list[str]) -> int:
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu_dir, guid, state_file, k0, k1 = argv[1], argv[2], argv[3], int(argv[4]), int(argv[5])
    md = read_model_description(fmu_dir)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=guid, unzipDirectory=fmu_dir, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="other_process")
    fmu.instantiate()
    with open(state_file, "rb") as f:
        state = fmu.deSerializeFMUstate(f.read())
    fmu.setFMUstate(state)
    fmu.freeFMUstate(state)
    rows = drive(fmu, vr, k0, k1)
    fmu.terminate()
    fmu.freeInstance()
    print(encode(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
