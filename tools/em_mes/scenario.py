"""Scenario files: one JSON file drives the fmpy master, the native master and the monolithic
reference. Parameters are given by FMU variable name.

The format is the JSON Schema `scenario.schema.json` next to this module. Both loaders (this
one and the Rust one, cosim/src/scenario.rs) check a file against it with the same small
validator of the keywords the schema uses, so that they accept exactly the same files; the
names inside `plant` and `controller` are checked against the FMUs' variables by
`check_parameters` once the FMUs are known. Every error is a `ScenarioError`: one line naming
the file and the key.
"""

from __future__ import annotations

import difflib
import json
import math
import numbers
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

#: The format of a scenario file.
SCHEMA_PATH = Path(__file__).with_name("scenario.schema.json")
SCHEMA = json.loads(SCHEMA_PATH.read_text())
#: Former key names, accepted with a deprecation warning: old -> new.
ALIASES = {"exchange": "coupling"}
#: What the master does with the controller's output u, and the controller's `coupling`
#: parameter that matches each.
COUPLINGS = {"derivatives": 1, "jacobi": 2, "held": 3}


class ScenarioError(ValueError):
    """A scenario file or value that does not fit the format: one line naming the file and the key."""


class ScenarioDeprecation(FutureWarning):
    """A scenario file uses a former key name (shown by default: it is meant for the file's author)."""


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
    # What the master does with the controller's output u: "derivatives" (default: plant
    # first, u's derivatives forwarded), "held" (plant first, u held) or "jacobi" (both step
    # from the values of t, u held).
    coupling: str = "derivatives"

    #: Where the scenario came from (its file), for the error messages; not a field.
    source = "scenario"

    def __post_init__(self):
        error = validate(asdict(self), SCHEMA)
        if error:
            raise ScenarioError(f"{self.source}: {error}")

    @staticmethod
    def load(path) -> Scenario:
        return Scenario.from_dict(read_json(path), path)

    @staticmethod
    def from_dict(data, source="scenario") -> Scenario:
        """A scenario from the parsed JSON of a file (validated, the former key names renamed)."""
        error = validate(data, SCHEMA)
        if error:
            raise ScenarioError(f"{source}: {error}")
        data = dict(data)
        for old, new in ALIASES.items():
            if old in data:
                if new in data:
                    raise ScenarioError(f"{source}: key '{old}': the former name of '{new}': give only '{new}'")
                warnings.warn(f"{source}: the scenario key '{old}' is deprecated: call it '{new}'",
                              ScenarioDeprecation, stacklevel=3)
                data[new] = data.pop(old)
        sc = Scenario(**data)
        sc.source = str(source)
        return sc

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
        error = validate(data, SCHEMA)
        if error:
            raise ScenarioError(f"{self.source}: {error}")
        sc = Scenario(**data)
        sc.source = self.source
        return sc


# --- reading a file ---------------------------------------------------------------------------
def _no_constant(name):
    raise ValueError(f"{name} is not a JSON number")


def _int(text: str):
    # As serde_json (the Rust loader) reads it: an integer outside i64/u64 is a float.
    n = int(text)
    return n if -(2**63) <= n < 2**64 else float(text)


def read_json(path) -> Any:
    """A JSON file; a missing file or broken JSON is a ScenarioError naming the file (and the line)."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"{path}: cannot be read: {e}") from None
    try:
        data = json.loads(text, parse_constant=_no_constant, parse_int=_int)
    except json.JSONDecodeError as e:
        raise ScenarioError(f"{path}:{e.lineno}:{e.colno}: not valid JSON: {e.msg}") from None
    except ValueError as e:  # NaN, Infinity
        raise ScenarioError(f"{path}: not valid JSON: {e}") from None
    if any(isinstance(x, float) and not math.isfinite(x) for x in _numbers(data)):
        raise ScenarioError(f"{path}: not valid JSON: a number out of range")
    return data


def _numbers(data):
    if isinstance(data, dict):
        for v in data.values():
            yield from _numbers(v)
    elif isinstance(data, list):
        for v in data:
            yield from _numbers(v)
    elif isinstance(data, (int, float)):
        yield data


# --- the validator of the schema's keywords ------------------------------------------------------
_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "boolean": lambda v: isinstance(v, bool),
    "integer": lambda v: isinstance(v, numbers.Integral) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, numbers.Real) and not isinstance(v, bool),
    "null": lambda v: v is None,
}


def _show(value) -> str:
    return json.dumps(value) if not isinstance(value, (dict, list)) else ("an object" if isinstance(value, dict)
                                                                          else "an array")


def did_you_mean(name: str, known) -> str:
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f"; did you mean '{close[0]}'?" if close else ""


def validate(value, schema: dict, path: str = "") -> str | None:
    """The first way `value` does not fit `schema` ("key 'a.b': reason"), or None. The keywords
    the scenario schema uses: type, enum, minimum, exclusiveMinimum, maximum, properties,
    additionalProperties, items (the Rust loader implements the same)."""
    where = f"key '{path}'" if path else "the file"

    types = schema.get("type")
    if types is not None:
        types = [types] if isinstance(types, str) else types
        if not any(_TYPES[t](value) for t in types):
            want = " or ".join(f"an {t}" if t in ("integer", "object", "array") else f"a {t}" for t in types)
            return f"{where}: must be {want}, not {_show(value)}"
    if "enum" in schema and value not in schema["enum"]:
        options = ", ".join(json.dumps(x) for x in schema["enum"])
        hint = did_you_mean(value, [x for x in schema["enum"] if isinstance(x, str)]) if isinstance(value, str) else ""
        return f"{where}: must be one of {options}, not {_show(value)}{hint}"
    if _TYPES["number"](value):
        if "minimum" in schema and value < schema["minimum"]:
            return f"{where}: must be at least {schema['minimum']}, not {_show(value)}"
        if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
            return f"{where}: must be greater than {schema['exclusiveMinimum']}, not {_show(value)}"
        if "maximum" in schema and value > schema["maximum"]:
            return f"{where}: must be at most {schema['maximum']}, not {_show(value)}"
    if isinstance(value, dict):
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for key, item in value.items():
            sub = f"{path}.{key}" if path else key
            if key in props:
                error = validate(item, props[key], sub)
            elif extra is False:
                return f"key '{sub}': unknown{did_you_mean(key, props)} (known: {', '.join(props)})"
            elif isinstance(extra, dict):
                error = validate(item, extra, sub)
            else:
                error = None
            if error:
                return error
    if isinstance(value, list) and isinstance(schema.get("items"), dict):
        for n, item in enumerate(value):
            error = validate(item, schema["items"], f"{path}[{n}]")
            if error:
                return error
    return None


# --- the names inside plant and controller ----------------------------------------------------
def check_parameters(scenario: Scenario, plant_md, controller_md) -> None:
    """Every name in `plant` and `controller` is a variable of that FMU that a master may set
    before initialization, with a value of its type (fmpy model descriptions)."""
    for group, md in (("plant", plant_md), ("controller", controller_md)):
        variables = {v.name: v for v in md.modelVariables}
        model = md.coSimulation.modelIdentifier if md.coSimulation else md.modelName
        settable = [n for n, v in variables.items() if _settable(v)]
        for name, value in getattr(scenario, group).items():
            where = f"{scenario.source}: key '{group}.{name}'"
            v = variables.get(name)
            if v is None:
                raise ScenarioError(f"{where}: {model} has no variable '{name}'{did_you_mean(name, settable)}")
            if not _settable(v):
                raise ScenarioError(f"{where}: {model}'s '{name}' is {v.causality} ({v.variability}): "
                                    "a scenario sets only parameters and inputs")
            real = not isinstance(value, bool)
            integer = real and float(value).is_integer()
            # (FMI 2.0 type names, then FMI 3.0's.)
            ok = {"Real": real, "Integer": integer, "Boolean": True,
                  "Float64": real, "Int32": integer}.get(v.type, False)
            if not ok:
                article = "an" if v.type[0] in "AEIOU" else "a"
                raise ScenarioError(f"{where}: {model}'s '{name}' is {article} {v.type} variable, not {_show(value)}")


def _settable(v) -> bool:
    """Settable in Instantiated (FMI 2.0 §4.2.4): not constant, and an input or with initial exact or approx."""
    return v.variability != "constant" and (v.causality == "input" or v.initial in ("exact", "approx")
                                           or (v.causality == "parameter" and v.initial is None))
