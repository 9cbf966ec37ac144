"""Scenario files: one JSON file drives the fmpy master, the native master and the monolithic
reference. Parameters are given by FMU variable name."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class Scenario:
    """One run of the loop."""

    name: str = "default"
    description: str = ""
    step_size: float = 1e-5
    cycles: int = 1
    plant: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    # Record every `record_every` macro steps of the cycles listed in `record_cycles`
    # (1-based; empty list: every cycle). record_every = 0 records no trace.
    record_every: int = 10
    record_cycles: list[int] = field(default_factory=list)
    # How the master passes the signals: "derivatives" (default: plant first, u's derivatives
    # forwarded), "held" (plant first, u held) or "jacobi" (both step from the values of t).
    exchange: str = "derivatives"

    @staticmethod
    def load(path) -> Scenario:
        data = json.loads(Path(path).read_text())
        known = set(Scenario.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"{path}: unknown scenario keys {sorted(unknown)} (known: {sorted(known)})")
        return Scenario(**data)

    def save(self, path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=2) + "\n")

    def with_(self, **changes) -> Scenario:
        """A copy with `changes`; `plant` and `controller` are merged into the existing ones."""
        data = asdict(self)
        for key, value in changes.items():
            if key in ("plant", "controller"):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return Scenario(**data)
