"""A cycle loop in which an external tuner drives the controller FMU's gains (issue 6).

The same Gauss-Seidel loop as tools/master.py (it reuses master.Fmu), with one addition: at the
last communication point before the cycle boundary the master reads the tracking error z
(controller outputs z1..z3, the cycle's end), computes the cycle cost Q itself with the
controller's weights, asks the tuner for the next cycle's gains and sets the tunable parameters
K1_external..k_external. The event step that follows makes the controller finish the cycle and
apply them (through its safeguard), so the tuner's gains act from the very next cycle: no cycle
of delay. The master's Q is checked against the controller's Q output after the event step.

    loop = CycleLoop(scenario_dict_plant, scenario_dict_controller, h=1e-4)
    for cycle in range(n):
        info = loop.run_cycle(decide)   # decide(Q, z_end) -> (K1, K2, K3, k) or None

With `external_gains` false the hook is simply not used and the FMU's own learner runs.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from master import CONTROLLER_FMU, MEASURED, PLANT_FMU, Fmu  # noqa: E402

EXTERNAL = ("K1_external", "K2_external", "K3_external", "k_external")


def admissible(g) -> bool:
    """Routh-Hurwitz for s^3 - K3 s^2 - K2 s - K1, and k > 0 (the controller's safeguard)."""
    k1, k2, k3, k = g
    a2, a1, a0 = -k3, -k2, -k1
    return all(math.isfinite(x) for x in g) and a2 > 0 and a0 > 0 and a2 * a1 > a0 and k > 0


class CycleLoop:
    def __init__(self, plant: dict, controller: dict, h: float, initial_gains=None,
                 plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU):
        self.h = h
        self.plant = Fmu(plant_fmu, "plant")
        self.controller = Fmu(controller_fmu, "controller")
        c = self.controller
        cycle_time = float(controller.get("cycle_time", c.var("cycle_time").start))
        self.steps = round(cycle_time / h)
        self.weights = [float(controller.get(n, c.var(n).start)) for n in ("C1", "C2", "C3")]
        self.scale = float(controller.get("cost_scale", c.var("cost_scale").start))
        params = dict(controller)
        if initial_gains is not None:
            params.update(dict(zip(EXTERNAL, initial_gains)))
        for fmu, p in ((self.plant, plant), (self.controller, params)):
            fmu.setup(0.0, None)
            fmu.set_parameters(p)
            fmu.enter_init()
        self.get_y = self.plant.real_getter(MEASURED)
        self.set_y = c.real_setter(MEASURED)
        self.get_u = c.real_getter(("u",))
        self.set_u = self.plant.real_setter(("u",))
        self.set_y(self.get_y())
        self.set_u(self.get_u())
        self.plant.exit_init()
        c.exit_init()
        self.get_du = c.derivative_getter("u", (1, 2))
        self.set_du = self.plant.derivative_setter("u", (1, 2))
        self.set_du(self.get_du())
        self.plant_step, self.controller_step = self.plant.stepper(), c.stepper()
        self.set_plant_cycle = self.plant.integer_setter("cycle")
        self.set_controller_cycle = c.integer_setter("cycle")
        self.get_z = c.real_getter(("z1", "z2", "z3"))
        self.get_gains = c.real_getter(("K1", "K2", "K3", "k", "Q", "K1_centre", "K2_centre", "K3_centre", "k_centre"))
        self.set_external = c.real_setter(EXTERNAL)
        self.k_total = 0
        self.cycle = 0

    def cost(self, z) -> float:
        return sum(w * (self.scale * zi) ** 2 for w, zi in zip(self.weights, z))

    def run_cycle(self, decide=None) -> dict:
        """Run one cycle. `decide(Q, z_end)` (optional) returns the next cycle's gains."""
        import ctypes

        self.cycle += 1
        before = list(self.get_gains())
        h, steps = self.h, self.steps
        q_master = z_end = None
        for k in range(steps):
            t = self.k_total * h
            if k == steps - 1:
                if decide is not None:
                    g = decide(q_master, z_end)
                    if g is not None:
                        self.set_external((ctypes.c_double * 4)(*[float(x) for x in g]))
                self.set_plant_cycle(self.cycle)
                self.set_controller_cycle(self.cycle)
            self.plant_step(t, h)
            self.set_y(self.get_y())
            self.controller_step(t, h)
            self.set_u(self.get_u())
            self.set_du(self.get_du())
            self.k_total += 1
            if k == steps - 2:
                z_end = tuple(self.get_z())
                q_master = self.cost(z_end)
        after = list(self.get_gains())
        q = after[4]
        if not math.isclose(q, q_master, rel_tol=1e-9, abs_tol=1e-12):
            raise RuntimeError(f"cycle {self.cycle}: master's Q {q_master} differs from the controller's {q}")
        return {
            "cycle": self.cycle,
            "gains": before[:4],
            "centre": before[5:9],
            "Q": q,
            "z_end": z_end,
            "rejections": int(self.controller.get("rejections")),
            "next_gains": after[:4],
        }

    def close(self):
        self.plant.close()
        self.controller.close()
