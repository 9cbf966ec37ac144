"""An independent Python transcription of the plant (paper eq. nonlin_model, SI units), used as
a reference for the FMU: the state equation, its RK4 integration on equal substeps, and the
holding current. Written from the paper's equations, not from the Rust source.

    m x'' = k (x0 - x) - eta x' - a i^2 / (2 (b + x)^2)
    di/dt = (b + x)/a (u - R i) + i x'/(b + x)
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Params:
    mass: float = 0.27
    coil_resistance: float = 6.0
    damping: float = 7.53
    spring_stiffness: float = 1.58e5
    spring_rest_position: float = 8e-3
    coil_a: float = 14.96e-6
    coil_b: float = 4e-5

    def holding_current(self, x: float) -> float:
        """The current whose force a i^2/(2(b+x)^2) balances the spring at x."""
        g = self.coil_b + x
        return g * math.sqrt(2.0 * self.spring_stiffness * (self.spring_rest_position - x) / self.coil_a)

    def f(self, s: tuple[float, float, float], u: float) -> tuple[float, float, float]:
        x, v, i = s
        g = self.coil_b + x
        force = self.coil_a * i * i / (2.0 * g * g)
        acc = (self.spring_stiffness * (self.spring_rest_position - x) - self.damping * v - force) / self.mass
        di = g / self.coil_a * (u - self.coil_resistance * i) + i * v / g
        return (v, acc, di)


def rk4(p: Params, s, u, t: float, h: float, max_substep: float = 5e-6):
    """Integrate from t to t + h with classical RK4 on ceil(h/max_substep) equal substeps;
    u is a function of absolute time."""
    n = max(1, math.ceil(h / max_substep))
    dt = h / n
    for k in range(n):
        tk = t + k * dt
        k1 = p.f(s, u(tk))
        k2 = p.f(tuple(a + 0.5 * dt * b for a, b in zip(s, k1)), u(tk + 0.5 * dt))
        k3 = p.f(tuple(a + 0.5 * dt * b for a, b in zip(s, k2)), u(tk + 0.5 * dt))
        k4 = p.f(tuple(a + dt * b for a, b in zip(s, k3)), u(tk + dt))
        s = tuple(a + dt / 6.0 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4))
    return s
