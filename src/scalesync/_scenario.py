"""Scenario and model files (TOML): what the command line reads.

A model file has ``[agent]`` and optionally ``[design]``; a scenario file adds
``[network]`` and ``[simulation]``::

    [agent]                 # example = 1 | 2, or the matrices A, B and optionally C
    example = 1
    [design]
    coupling = "partial"    # "full" needs C = I
    rho = 1.0
    gains = "paper"         # "paper" (examples only) or "designed" (default); or K, F, P, ...
    [network]
    generator = "paper"     # paper | path | ring | star | random_tree | scale_free |
    number = 2              #   erdos_renyi | forest | edges | file
    [simulation]
    t_final = 200.0
    until = 1e-3            # stop at this relative sync error (t_final caps the run)
    seed = 7
    ic_size = [1.0, 10.0]

The deployment tables are optional (each one keyword of :func:`scalesync.simulate`)::

    [sampling]              # digital clocks with zero-order holds
    period = 0.05
    offsets = "random"      # a number (a common clock), "random", or one per agent
    jitter = 0.005
    [delay]                 # constant delays
    input = 0.02            # one number, or one per agent
    communication = 0.05    # one number, or one per receiving agent
    history = "constant"    # or "zero"
    [noise]
    measurement = 1e-3
    process = 0.0
    [switching]             # with [sampling]
    link_failure = 0.1
    networks = [{ generator = "paper", number = 1 }, { generator = "path", n_agents = 3 }]
    dwell = 2.0             # or times = [...]

Every error names the file, the line, the table and the key.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import _network as networks
from ._agent import Agent
from ._design import Design, design
from ._errors import MemoryLimitError
from ._examples import example
from ._network import Network
from ._toml import ScenarioError, Source, call, read_toml
from ._validation import as_positive_float

__all__ = ["Scenario", "ScenarioError", "load_model", "load_scenario"]


AGENT_KEYS: tuple[str, ...] = ("example", "A", "B", "C")
DESIGN_KEYS: tuple[str, ...] = (
    "coupling",
    "gains",
    "kind",
    "P",
    "K",
    "Gamma_x",
    "P_d",
    "F",
    "observer_decay",
    "target_decay",
    "coupling_gain",
)

_KEYS: dict[str, tuple[str, ...]] = {
    "agent": AGENT_KEYS,
    "design": (*DESIGN_KEYS, "rho"),
    "network": (
        "generator",
        "number",
        "n_agents",
        "edges",
        "file",
        "roots",
        "seed",
        "extra_edges",
        "m",
        "hubs",
        "p",
        "n_roots",
        "direction",
    ),
    "simulation": (
        "t_final",
        "until",
        "seed",
        "ic_size",
        "engine",
        "method",
        "rtol",
        "atol",
        "saturation",
        "max_points",
        "max_steps",
        "max_wall_time",
        "threads",
        "error_estimate",
        "x0",
        "xr0",
        "controller0",
    ),
}

#: The deployment tables: each builds one option object of :func:`scalesync.simulate`.
DEPLOYMENT: dict[str, tuple[str, ...]] = {
    "sampling": ("period", "offsets", "jitter"),
    "delay": ("input", "communication", "history"),
    "noise": ("measurement", "process"),
    "switching": ("networks", "dwell", "times", "link_failure"),
}
_KEYS.update(DEPLOYMENT)

_GENERATORS: dict[str, tuple[Callable[..., Network], tuple[str, ...]]] = {
    "path": (networks.path, ("n_agents",)),
    "ring": (networks.ring, ("n_agents",)),
    "star": (networks.star, ("n_agents", "direction")),
    "random_tree": (networks.random_tree, ("n_agents", "extra_edges", "seed")),
    "scale_free": (networks.scale_free, ("n_agents", "m", "hubs", "seed")),
    "erdos_renyi": (networks.erdos_renyi, ("n_agents", "p", "roots", "seed")),
    "forest": (networks.forest, ("n_agents", "n_roots", "extra_edges", "seed")),
}


def _read(path: str | Path) -> tuple[dict[str, Any], Source]:
    return read_toml(path, _KEYS)


def _agent(data: dict[str, Any], src: Source) -> tuple[Agent, int | None]:
    spec = data.get("agent")
    if spec is None:
        raise ScenarioError(f"{src.path}: missing table [agent]")
    if "example" in spec:
        both = [k for k in ("A", "B", "C") if k in spec]
        if both:
            raise src.error(
                "agent", both[0], "give either `example` or the matrices A, B (and C), not both"
            )
        number = spec["example"]
        if number not in (1, 2):
            raise src.error("agent", "example", f"must be 1 or 2; got {number!r}")
        return example(number).agent, number
    for key in ("A", "B"):
        if key not in spec:
            raise src.error(
                "agent", None, f"give `example` or the matrices A and B (missing {key})"
            )
    return call(src, "agent", None, Agent, spec["A"], spec["B"], spec.get("C")), None


def design_options(data: dict[str, Any], src: Source, number: int | None) -> dict[str, Any]:
    """The keyword arguments of :func:`scalesync.design` that ``[design]`` asks for.

    ``gains = "paper"`` (examples only) adds the paper's gains and partial-state coupling;
    ``gains = "designed"`` (the default) leaves every gain to the design.
    """
    kwargs = dict(data.get("design", {}))
    gains_mode = kwargs.pop("gains", "designed")
    if gains_mode == "paper":
        if number is None:
            raise src.error("design", "gains", "'paper' needs [agent] example = 1 or 2")
        given = [k for k in example(number).gains if k in kwargs]
        if given:
            raise src.error(
                "design",
                given[0],
                "gains = 'paper' takes the paper's gains: remove this key, or set "
                "gains = 'designed' to give your own",
            )
        for k, v in example(number).gains.items():
            kwargs.setdefault(k, v)
        kwargs.setdefault("coupling", "partial")
    elif gains_mode != "designed":
        raise src.error("design", "gains", f"must be 'paper' or 'designed'; got {gains_mode!r}")
    return kwargs


def _design(data: dict[str, Any], src: Source, agent: Agent, number: int | None) -> Design:
    kwargs = design_options(data, src, number)
    try:
        return design(agent, **kwargs)
    except (ValueError, TypeError) as exc:
        bad = next(
            (k for k in kwargs if f"`{k}`" in str(exc) or k in str(exc).split(":")[0]), None
        )
        raise src.error("design", bad, str(exc)) from exc


def _named(exc: BaseException, keys: Any, table: str = "") -> str | None:
    """The first of ``keys`` an error message names (as `key`, or `table.key`)."""
    text = str(exc)
    return next((k for k in keys if f"`{k}`" in text or (table and f"`{table}.{k}`" in text)),
                None)  # fmt: skip


def _network(data: dict[str, Any], src: Source) -> Network:
    spec = data.get("network")
    if spec is None:
        raise ScenarioError(f"{src.path}: missing table [network]")
    return network_from(spec, src)


class _Entry:
    """Where one entry of an array of tables is: its errors name the array's table, key
    and line, and the entry."""

    def __init__(self, src: Source, table: str, key: str, label: str) -> None:
        self.src, self.table, self.key, self.label = src, table, key, label
        self.path = src.path

    def error(self, table: str, key: str | None, problem: str) -> ScenarioError:
        inner = f"{key}: " if key else ""
        return self.src.error(self.table, self.key, f"{self.label}: {inner}{problem}")


def network_from(spec: dict[str, Any], src: Any, table: str = "network") -> Network:
    """The network a ``[network]`` table (or one like it, in ``table``) describes;
    ``src``: the :class:`Source`, or an :class:`_Entry` of one."""
    gen = spec.get("generator")
    if gen is None:
        raise src.error(table, None, "missing key `generator`")
    if gen == "paper":
        return call(src, table, "number", networks.paper_network, spec.get("number", 1))
    if gen in ("edges", "file"):
        for key in ("n_agents", "roots"):
            if key not in spec:
                raise src.error(table, None, f"generator '{gen}' needs `{key}`")
        if gen == "edges":
            if "edges" not in spec:
                raise src.error(table, None, "generator 'edges' needs `edges = [[j, i, w], ...]`")
            edges = spec["edges"]
            key = "edges"
        else:
            if "file" not in spec:
                raise src.error(table, None, "generator 'file' needs `file = \"edges.csv\"`")
            path = (src.path.parent / spec["file"]).resolve()
            try:
                edges = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
            except (OSError, ValueError) as exc:
                raise src.error(table, "file", f"cannot read edge list {path}: {exc}") from exc
            key = "file"
        return call(
            src, table, key, Network.from_edges, spec["n_agents"], edges, roots=spec["roots"]
        )
    if gen not in _GENERATORS:
        valid = ", ".join(["paper", "edges", "file", *_GENERATORS])
        raise src.error(table, "generator", f"unknown generator {gen!r}; choose one of {valid}")
    fn, params = _GENERATORS[gen]
    if "n_agents" not in spec:
        raise src.error(table, None, f"generator '{gen}' needs `n_agents`")
    extra = [k for k in spec if k not in (*params, "generator")]
    if extra:
        raise src.error(
            table, extra[0], f"not a parameter of '{gen}' (it takes {', '.join(params)})"
        )
    kwargs = {k: spec[k] for k in params if k in spec and k != "n_agents"}
    if "roots" in kwargs and not isinstance(kwargs["roots"], list):
        raise src.error(table, "roots", f"must be a list of agents; got {kwargs['roots']!r}")
    if "roots" in kwargs:
        kwargs["roots"] = tuple(kwargs["roots"])
    try:
        return fn(spec["n_agents"], **kwargs)
    except (ValueError, TypeError, MemoryLimitError) as exc:
        raise src.error(table, _named(exc, spec), str(exc)) from exc


def _build(src: Source, table: str, cls: Any, spec: dict[str, Any]) -> Any:
    """``cls(**spec)``; an error names the key it is about."""
    try:
        return cls(**spec)
    except (ValueError, TypeError) as exc:
        raise src.error(table, _named(exc, spec), str(exc)) from exc


def deployment(data: dict[str, Any], src: Source) -> dict[str, Any]:
    """The options of :func:`scalesync.simulate` the deployment tables ask for
    (``sampling``, ``delay``, ``noise``, ``switching``), each built and checked here."""
    from ._simulate import Delay, Noise, Sampling, Switching

    classes = {"sampling": Sampling, "delay": Delay, "noise": Noise, "switching": Switching}
    out = {}
    for table, cls in classes.items():
        if table not in data:
            continue
        spec = dict(data[table])
        for key in ("offsets", "input", "communication", "times"):
            if isinstance(spec.get(key), list):
                spec[key] = np.asarray(spec[key], dtype=float)
        if table == "sampling" and "period" not in spec:
            raise src.error("sampling", None, "missing key `period` (the clocks' period)")
        if table == "switching" and "networks" in spec:
            graphs = spec["networks"]
            if not isinstance(graphs, list) or not all(isinstance(g, dict) for g in graphs):
                raise src.error(
                    "switching",
                    "networks",
                    "must be a list of tables like [network]'s: "
                    '[{ generator = "paper", number = 1 }, ...]',
                )
            spec["networks"] = [
                network_from(g, _Entry(src, "switching", "networks", f"network {k}"))
                for k, g in enumerate(graphs)
            ]
        out[table] = _build(src, table, cls, spec)
    return out


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario: the design, the network and the simulation options."""

    design: Design
    network: Network
    options: dict[str, Any]
    path: Path
    source: Source

    def run(self, *, progress: bool = True) -> Any:
        """Simulate the scenario; errors in the options name their key and line."""
        from ._simulate import simulate

        try:
            return simulate(self.design, self.network, progress=progress, **self.options)
        except (ValueError, TypeError) as exc:
            for table, keys in DEPLOYMENT.items():
                key = _named(exc, keys, table)
                if table in self.options and (key or f"`{table}`" in str(exc)):
                    raise self.source.error(table, key, str(exc)) from exc
            raise self.source.error("simulation", _named(exc, self.options), str(exc)) from exc


def load_model(path: str | Path) -> Design:
    """Read a model file (``[agent]`` and optionally ``[design]``) and design its protocol."""
    data, src = _read(path)
    agent, number = _agent(data, src)
    return _design(data, src, agent, number)


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario file; the design and the network are built (and checked) here."""
    data, src = _read(path)
    agent, number = _agent(data, src)
    d = _design(data, src, agent, number)
    net = _network(data, src)
    if "simulation" not in data:
        raise ScenarioError(f"{src.path}: missing table [simulation] (it needs at least `seed`)")
    options = dict(data["simulation"])
    given = all(k in options for k in ("x0", "xr0", "controller0"))
    if "seed" not in options and not given:
        raise src.error(
            "simulation",
            None,
            "missing `seed = <int>`: initial conditions are drawn (or give x0, xr0 and "
            "controller0)",
        )
    _check_options(options, src)
    if "ic_size" in options:
        options["ic_size"] = tuple(options["ic_size"])
    options |= deployment(data, src)
    return Scenario(d, net, options, Path(path), src)


def _check_options(options: dict[str, Any], src: Source) -> None:
    """Check the [simulation] values that need no design or network, naming the line."""
    from ._simulate import _options as opt

    checks: dict[str, Callable[[Any], Any]] = {
        "until": opt.check_until,
        "rtol": opt.check_rtol,
        "ic_size": opt.check_ic_size,
        "seed": opt.check_seed,
        "max_points": opt.check_max_points,
        "t_final": lambda v: as_positive_float(v, "t_final"),
    }
    for key, check in checks.items():
        if key in options:
            try:
                check(options[key])
            except (ValueError, TypeError) as exc:
                raise src.error("simulation", key, str(exc)) from exc
