"""Checks of a campaign file's values that need more than a type: network families and
``[simulation]`` values, each checked as every run would check it, with the campaign file's
table and key in the message; and the file a specification is written back as."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from .._toml import Source, call
from ._families import FAMILIES

if TYPE_CHECKING:
    from ._spec import CampaignSpec

__all__ = ["DEPLOYMENT", "check_family", "deployment_axes", "simulation_value", "spec_to_toml"]


def check_family(src: Source, family: str, params: dict[str, Any], sizes: tuple[int, ...]) -> None:
    """The parameters of one family, checked now (not once per run on the workers), and
    one small network built with them."""
    table = f"families.{family}"
    for key, value in params.items():
        number = not isinstance(value, bool) and isinstance(value, int | float)
        if key in ("m", "n_roots") and not (number and isinstance(value, int) and value >= 1):
            raise src.error(table, key, f"must be an integer >= 1; got {value!r}")
        if key == "extra_edges_per_agent" and not (number and 0 <= value <= 1e3):
            raise src.error(table, key, f"must be a number in [0, 1000]; got {value!r}")
        if key == "mean_degree" and not (number and 0 < value < math.inf):
            raise src.error(table, key, f"must be a finite number > 0; got {value!r}")
        if key == "direction" and value not in ("out", "both"):
            raise src.error(table, key, f"must be 'out' or 'both'; got {value!r}")
    if "n_roots" in params and params["n_roots"] > min(sizes):
        raise src.error(
            table,
            "n_roots",
            f"{params['n_roots']} roots exceed the smallest size {min(sizes)} in [sweep] sizes",
        )
    small = min(min(sizes), 64)
    if FAMILIES[family].sizes is not None:
        small = min(sizes)
    try:
        FAMILIES[family].build(small, np.random.SeedSequence(0), params)
    except (ValueError, TypeError) as exc:
        raise src.error("sweep", "sizes", f"family {family!r}: {exc}") from exc


def simulation_value(src: Source, key: str, value: Any) -> Any:
    """One [simulation] value, checked as every run would check it (so a bad value is one
    error now, not one stored ``error`` per run after the cluster started)."""
    from .._simulate import _options as opt
    from .._simulate._engines._registry import method_names
    from .._validation import as_count, as_positive_float

    if key == "method":
        known = ["auto", *method_names()]
        if value not in known:
            raise src.error("simulation", key, f"unknown method {value!r}; choose one of {known}")
        return value
    checks: dict[str, Callable[[Any], Any]] = {
        "tol": lambda v: opt.check_level(v, "tol"),
        "rtol": opt.check_rtol,
        "max_points": opt.check_max_points,
        "max_steps": lambda v: as_count(v, "max_steps"),
    }
    check = checks.get(key, lambda v: as_positive_float(v, key))
    call(src, "simulation", key, check, value)
    return value


def _toml_value(value: Any) -> str:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return json.dumps(value)


def spec_to_toml(spec: CampaignSpec) -> str:
    """A campaign file that :func:`parse_campaign` reads back as ``spec``."""
    lines = [
        "[campaign]",
        f"name = {_toml_value(spec.name)}",
        f"seed = {spec.seed}",
        f"trajectories = {_toml_value(spec.trajectories)}",
        "",
        "[agent]",
    ]
    lines += [f"{k} = {_toml_value(v)}" for k, v in spec.agent.items()]
    lines += ["", "[design]", 'gains = "designed"']
    lines += [f"{k} = {_toml_value(v)}" for k, v in spec.design.items()]
    lines += [
        "",
        "[sweep]",
        f"families = {_toml_value(list(spec.families))}",
        f"sizes = {_toml_value(list(spec.sizes))}",
        f"seeds = {spec.seeds}",
        f"ic_magnitudes = {_toml_value(list(spec.ic_magnitudes))}",
        f"rho = {_toml_value(list(spec.rhos))}",
    ]
    for axis, values in spec.deployment.items():
        lines.append(f"{axis} = {_toml_value(list(values))}")
    for family, params in spec.families.items():
        if params:
            lines += ["", f"[families.{family}]"]
            lines += [f"{k} = {_toml_value(v)}" for k, v in params.items()]
    lines += ["", "[simulation]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in spec.simulation.items()]
    return "\n".join(lines) + "\n"


#: The deployment axes a campaign may sweep, with the tag each puts in a run's key.
DEPLOYMENT: dict[str, str] = {
    "sampling_period": "h",
    "input_delay": "tau_in",
    "communication_delay": "tau_c",
    "link_failure": "p",
}


def deployment_axes(
    src: Source, data: dict[str, Any], positive_list: Any
) -> dict[str, tuple[float, ...]]:
    """The deployment axes of ``[sweep]``, checked (see :data:`DEPLOYMENT`);
    ``positive_list`` reads a list of positive numbers."""
    out: dict[str, tuple[float, ...]] = {}
    for axis in DEPLOYMENT:
        if axis not in data["sweep"]:
            continue
        if axis != "link_failure":
            out[axis] = positive_list(src, data, axis, float)
            continue
        value = data["sweep"][axis]
        if not isinstance(value, list) or not value or any(
            isinstance(v, bool) or not isinstance(v, int | float) or not 0 <= v < 1 for v in value
        ):  # fmt: skip
            raise src.error(
                "sweep", axis, f"must be a list of probabilities in [0, 1); got {value!r}"
            )
        out[axis] = tuple(float(v) for v in value)
    if "link_failure" in out and "sampling_period" not in out:
        raise src.error("sweep", "link_failure", "acts at the samples: give `sampling_period` too")
    return out
