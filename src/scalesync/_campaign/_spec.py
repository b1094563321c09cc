"""Campaign files: one design, many network families, sizes, seeds, initial conditions, ρ.

::

    [campaign]
    name = "example1"
    seed = 2026             # every run's seeds derive from this and the run's key
    trajectories = false    # also keep each run's trajectories (HDF5, one file per run)

    [agent]                 # as in scenario files: example = 1 | 2, or A, B, C
    example = 1

    [design]                # as in scenario files; ρ comes from [sweep]
    gains = "paper"

    [sweep]
    families = ["random_tree", "scale_free"]
    sizes = [3, 10, 100]
    seeds = 3               # repetitions of each (family, size, magnitude, ρ)
    ic_magnitudes = [1, 10, 100]   # magnitude M: entries ±U(M/10, M)
    rho = [0.1, 1.0, 10.0]
    sampling_period = [0.1, 0.3]   # optional deployment axes: sampled-data controllers,
    # input_delay = [0.05]         # input and communication delays (continuous-time),
    # communication_delay = [0.05]
    # link_failure = [0.0, 0.2]    # link failures at each sample (with sampling_period)

    [families.random_tree]  # optional parameters of each family
    extra_edges_per_agent = 1.0

    [simulation]            # per-run settings and budgets
    t_final = 1e4
    tol = 1e-3              # converged = relative sync error reached tol
    rtol = 1e-6
    max_steps = 200000
    max_wall_time = 120.0

A run's seeds derive from the campaign seed and its key without ρ, so runs that differ only
in ρ — and the same run of two campaigns with the same seed, e.g. two designs — see the
same network and initial conditions (and so do runs that differ only in a deployment
axis). A run's key is ``family/N=../ic=../rho=..(/h=..)(/tau_in=..)(/tau_c=..)(/p=..)/rep=..``;
together with a hash of everything that
determines its result (model, design options, family parameters, simulation settings and
the campaign seed) it identifies the run in the store, so rerunning a campaign skips what is
stored and a changed setting reruns exactly the runs it affects.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .._records import plain
from .._scenario import AGENT_KEYS, DESIGN_KEYS, design_options
from .._scenario import _agent as parse_agent
from .._simulate._options import LARGEST_STATE
from .._toml import ScenarioError, Source, parse_toml
from ._checks import DEPLOYMENT, check_family, deployment_axes, simulation_value, spec_to_toml
from ._families import FAMILIES

__all__ = ["BUILTIN", "CampaignSpec", "RunTask", "load_campaign"]

_KEYS: dict[str, tuple[str, ...]] = {
    "campaign": ("name", "seed", "trajectories"),
    "agent": AGENT_KEYS,
    "design": DESIGN_KEYS,
    "sweep": (
        "families",
        "sizes",
        "seeds",
        "ic_magnitudes",
        "rho",
        "sampling_period",
        "input_delay",
        "communication_delay",
        "link_failure",
    ),
    "families": ("*",),
    "simulation": (
        "t_final",
        "tol",
        "rtol",
        "method",
        "max_steps",
        "max_wall_time",
        "max_points",
        "saturation",
    ),
}

#: The most runs one campaign may define (each is a task, a key and a store row).
MAX_RUNS = 1_000_000

#: Built-in campaigns, by name (files shipped with scalesync).
BUILTIN: tuple[str, ...] = ("example1", "example2")

_SIM_DEFAULTS: dict[str, Any] = {
    "t_final": 1e4,
    "tol": 1e-3,
    "rtol": 1e-6,
    "method": "auto",
    "max_steps": 500_000,
    "max_wall_time": 300.0,
    "max_points": 400,
    "saturation": 1.0,
}


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (plain data: it travels to Dask workers)."""

    key: str
    config_hash: str
    family: str
    family_params: dict[str, Any]
    n_agents: int
    ic_magnitude: float
    rho: float
    rep: int
    agent: dict[str, Any]
    design: dict[str, Any]
    simulation: dict[str, Any]
    seed_entropy: int
    spawn_key: tuple[int, ...]
    trajectory_dir: str | None = None
    #: The run's value of each deployment axis the campaign sweeps (see DEPLOYMENT).
    deployment: dict[str, float] = field(default_factory=dict)

    @property
    def sampling_period(self) -> float | None:
        """The run's sampling period (None: continuous-time controllers)."""
        return self.deployment.get("sampling_period")

    def seeds(self) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
        """Independent seeds for the network and the initial conditions of this run."""
        root = np.random.SeedSequence(self.seed_entropy, spawn_key=self.spawn_key)
        net, ic = root.spawn(2)
        return net, ic


def _spawn_key(key: str) -> tuple[int, ...]:
    digest = hashlib.sha256(key.encode()).digest()
    return tuple(int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4))


@dataclass(frozen=True)
class CampaignSpec:
    """A parsed campaign file (see the module documentation for the format)."""

    name: str
    seed: int
    agent: dict[str, Any]
    design: dict[str, Any]
    families: dict[str, dict[str, Any]]
    sizes: tuple[int, ...]
    seeds: int
    ic_magnitudes: tuple[float, ...]
    rhos: tuple[float, ...]
    simulation: dict[str, Any]
    trajectories: bool = False
    source_text: str = field(default="", repr=False)
    source_path: str = ""
    #: The values of each deployment axis swept (see DEPLOYMENT); empty: none.
    deployment: dict[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def sampling_periods(self) -> tuple[float, ...]:
        """The sampling periods swept (empty: continuous-time controllers only)."""
        return self.deployment.get("sampling_period", ())

    def tasks(self, *, trajectory_dir: str | None = None) -> list[RunTask]:
        """Every run of the campaign, in a fixed order."""
        out = []
        for family, params in self.families.items():
            for N in self.sizes:
                for M in self.ic_magnitudes:
                    axes = [a for a in DEPLOYMENT if a in self.deployment]
                    grids = [self.deployment[a] for a in axes]
                    for rho, *values, rep in itertools.product(
                        self.rhos, *grids, range(self.seeds)
                    ):
                        draw = f"{family}/N={N}/ic={M:g}/rep={rep}"
                        where = "".join(
                            f"/{DEPLOYMENT[a]}={v:g}" for a, v in zip(axes, values, strict=True)
                        )
                        key = f"{family}/N={N}/ic={M:g}/rho={rho:g}{where}/rep={rep}"
                        config = {
                            "agent": self.agent,
                            "design": self.design,
                            "family_params": params,
                            "simulation": self.simulation,
                            "seed": self.seed,
                        }
                        blob = json.dumps(plain(config), sort_keys=True).encode()
                        out.append(
                            RunTask(
                                key=key,
                                config_hash=hashlib.sha256(blob).hexdigest()[:16],
                                family=family,
                                family_params=dict(params),
                                n_agents=N,
                                ic_magnitude=float(M),
                                rho=float(rho),
                                rep=int(rep),
                                agent=self.agent,
                                design=self.design,
                                simulation=self.simulation,
                                seed_entropy=self.seed,
                                spawn_key=_spawn_key(draw),
                                trajectory_dir=trajectory_dir if self.trajectories else None,
                                deployment=dict(zip(axes, map(float, values), strict=True)),
                            )
                        )
        return out


def _positive_list(src: Source, data: dict[str, Any], key: str, kind: type) -> tuple[Any, ...]:
    value = data["sweep"].get(key)
    if value is None:
        raise src.error("sweep", None, f"missing `{key}`")
    if not isinstance(value, list) or not value:
        raise src.error("sweep", key, "must be a non-empty list")
    for v in value:
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or (kind is int and not isinstance(v, int))
        ):
            raise src.error("sweep", key, f"entries must be {kind.__name__}s; got {v!r}")
        if not v > 0 or not np.isfinite(v):
            raise src.error("sweep", key, f"entries must be > 0; got {v!r}")
    twice = sorted({v for v in value if value.count(v) > 1})
    if twice:
        raise src.error("sweep", key, f"lists {twice[0]!r} more than once; give each value once")
    return tuple(kind(v) for v in value)


def parse_campaign(text: str, path: str | Path) -> CampaignSpec:
    """Parse a campaign from its TOML ``text`` (``path`` names it in errors)."""
    p = Path(path)
    data, src = parse_toml(text, p, _KEYS)
    camp = data.get("campaign", {})
    name = camp.get("name", p.stem)
    seed = camp.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise src.error(
            "campaign",
            "seed" if "seed" in camp else None,
            f"needs `seed = <non-negative int>`; got {seed!r}",
        )
    agent, number = parse_agent(data, src)
    agent_spec = {"A": agent.A.tolist(), "B": agent.B.tolist(), "C": agent.C.tolist()}
    design_spec = {
        k: np.asarray(v).tolist() if k in ("P", "K", "Gamma_x", "P_d", "F") else v
        for k, v in design_options(data, src, number).items()
    }
    if "sweep" not in data:
        raise ScenarioError(f"{p}: missing table [sweep]")
    families = data["sweep"].get("families")
    if not isinstance(families, list) or not families:
        raise src.error(
            "sweep",
            "families" if families is not None else None,
            f"`families` must be a non-empty list of {sorted(FAMILIES)}",
        )
    if len(set(map(str, families))) != len(families):
        raise src.error("sweep", "families", "lists a family more than once; give each once")
    params = data.get("families", {})
    fam: dict[str, dict[str, Any]] = {}
    for f in families:
        if f not in FAMILIES:
            raise src.error(
                "sweep", "families", f"unknown family {f!r}; choose from {sorted(FAMILIES)}"
            )
        given = dict(params.get(f, {}))
        allowed = FAMILIES[f].params
        for k in given:
            if k not in allowed:
                raise src.error(
                    f"families.{f}",
                    k,
                    f"not a parameter of {f!r} (it takes {', '.join(allowed) or 'none'})",
                )
        fam[f] = given
    for f in params:
        if f not in fam:
            raise src.error(
                f"families.{f}", None, f"family {f!r} is not listed in [sweep] families"
            )
    sizes = _positive_list(src, data, "sizes", int)
    for f in fam:
        allowed_sizes = FAMILIES[f].sizes
        if allowed_sizes is not None:
            bad = [N for N in sizes if N not in allowed_sizes]
            if bad:
                raise src.error(
                    "sweep",
                    "sizes",
                    f"family {f!r} exists only for sizes {allowed_sizes}; got {bad}",
                )
    for f, given in fam.items():
        check_family(src, f, given, sizes)
    seeds = data["sweep"].get("seeds", 1)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise src.error("sweep", "seeds", f"must be an integer >= 1; got {seeds!r}")
    mags = _positive_list(src, data, "ic_magnitudes", float)
    if max(mags) > LARGEST_STATE:
        raise src.error(
            "sweep", "ic_magnitudes", f"entries beyond {LARGEST_STATE:g} overflow float64"
        )
    rhos = _positive_list(src, data, "rho", float)
    deployment = deployment_axes(src, data, _positive_list)
    runs = len(fam) * len(sizes) * seeds * len(mags) * len(rhos)
    for grid in deployment.values():
        runs *= len(grid)
    if runs > MAX_RUNS:
        raise src.error(
            "sweep",
            None,
            f"the campaign defines {runs} runs (families × sizes × seeds × magnitudes × ρ "
            "× the deployment axes); "
            f"at most {MAX_RUNS} per campaign: split it into several",
        )
    sim = dict(_SIM_DEFAULTS)
    for k, v in data.get("simulation", {}).items():
        sim[k] = simulation_value(src, k, v)
    trajectories = camp.get("trajectories", False)
    if not isinstance(trajectories, bool):
        raise src.error("campaign", "trajectories", f"must be true or false; got {trajectories!r}")
    return CampaignSpec(
        name=str(name),
        seed=seed,
        agent=agent_spec,
        design=design_spec,
        families=fam,
        sizes=sizes,
        seeds=seeds,
        ic_magnitudes=mags,
        rhos=rhos,
        simulation=sim,
        trajectories=trajectories,
        source_text=text,
        source_path=str(p),
        deployment=deployment,
    )


def load_campaign(path_or_name: str | Path) -> CampaignSpec:
    """Read a campaign file, or a built-in campaign by name (:data:`BUILTIN`)."""
    if (
        isinstance(path_or_name, str)
        and path_or_name in BUILTIN
        and not Path(path_or_name).exists()
    ):
        text = resources.files(__package__).joinpath(f"builtin/{path_or_name}.toml").read_text()
        return parse_campaign(text, f"builtin:{path_or_name}.toml")
    p = Path(path_or_name)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ScenarioError(
            f"cannot read campaign {p}: {exc.strerror} (built-in campaigns: {', '.join(BUILTIN)})"
        ) from exc
    return parse_campaign(text, p)


def campaign_for(
    design: Any,
    *,
    name: str,
    seed: int,
    families: dict[str, dict[str, Any]],
    sizes: tuple[int, ...],
    seeds: int,
    ic_magnitudes: tuple[float, ...],
    simulation: dict[str, Any] | None = None,
    sampling_periods: tuple[float, ...] = (),
    deployment: dict[str, tuple[float, ...]] | None = None,
) -> CampaignSpec:
    """A campaign of one existing :class:`~scalesync.Design` (its gains, c, ρ) from Python."""
    g = design.gains.as_dict()
    options: dict[str, Any] = {k: np.asarray(v).tolist() for k, v in g.items()}
    options.update(
        coupling=design.coupling, kind=design.protocol.kind, coupling_gain=design.coupling_gain
    )
    agent = {k: getattr(design.agent, k).tolist() for k in ("A", "B", "C")}
    sim = dict(_SIM_DEFAULTS) | dict(simulation or {})
    axes = {k: tuple(float(v) for v in vs) for k, vs in (deployment or {}).items()}
    if sampling_periods:
        axes["sampling_period"] = tuple(float(h) for h in sampling_periods)
    spec = CampaignSpec(
        name=name,
        seed=seed,
        agent=agent,
        design=options,
        families=families,
        sizes=tuple(sizes),
        seeds=seeds,
        ic_magnitudes=tuple(float(m) for m in ic_magnitudes),
        rhos=(float(design.rho),),
        simulation=sim,
        deployment=axes,
    )
    text = spec_to_toml(spec)
    return parse_campaign(text, f"{name}.toml")
