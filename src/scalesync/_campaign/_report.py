"""``report``: tables and figures of what a campaign store holds, and a one-page HTML.

Figures (PNG): settling time against N per family (median and range of the converged
runs, with the median network floor ``ln(1/tol)/min Re λ(L̄)`` and the median input floor
of :func:`scalesync.input_floor`), the success rate per
family and initial-condition magnitude, the distribution of settling times and, for a
campaign with sampling periods, the sampling-period margin against N per family. The HTML
page embeds them (base64), so it is one self-contained file that opens in any browser.
"""

from __future__ import annotations

import base64
import html
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from .._files import atomic_path, check_writable_folder
from ._sweep import Campaign, open_campaign

__all__ = ["report"]


def _pyplot() -> Any:
    from ..plotting import _pyplot as get

    return get()


def _finite(values: list[Any]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def _fig_settling_vs_n(records: list[dict[str, Any]], path: Path) -> Path:
    """One panel per initial-condition magnitude: median and range per family, and the floor."""
    plt = _pyplot()
    mags = sorted({float(r["ic_magnitude"]) for r in records}) or [1.0]
    fig, axes = plt.subplots(
        1, len(mags), figsize=(4.2 * len(mags) + 1, 4.2), squeeze=False, sharey=True
    )
    for ax, M in zip(axes[0], mags, strict=True):
        sel = [r for r in records if float(r["ic_magnitude"]) == M]
        by_family: dict[str, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
        floors: dict[str, dict[int, list[float]]] = {
            "floor": defaultdict(list),
            "input_floor": defaultdict(list),
        }
        for r in sel:
            if r["converged"] and r["settling_time"] is not None:
                by_family[r["family"]][r["n_agents"]].append(float(r["settling_time"]))
            for key, by_n in floors.items():
                if r.get(key) is not None:
                    by_n[r["n_agents"]].append(float(r[key]))
        for family, by_n in sorted(by_family.items()):
            Ns = sorted(by_n)
            med = [float(np.median(by_n[N])) for N in Ns]
            line = ax.plot(Ns, med, "o-", label=family)[0]
            ax.fill_between(
                Ns,
                [min(by_n[N]) for N in Ns],
                [max(by_n[N]) for N in Ns],
                color=line.get_color(),
                alpha=0.15,
            )
        for key, style, label in (
            ("floor", "k--", "network floor"),
            ("input_floor", "k:", "input floor"),
        ):
            by_n = floors[key]
            Ns = sorted(N for N in by_n if max(by_n[N]) > 0)
            if Ns:
                ax.plot(Ns, [float(np.median(by_n[N])) for N in Ns], style, label=label)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("number of agents N")
        ax.set_title(f"initial magnitude {M:g}")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].set_ylabel("settling time (median, range)")
    axes[0, -1].legend(fontsize="small")
    fig.suptitle("settling time against N, per family")
    return _save(fig, path)


def _fig_success(records: list[dict[str, Any]], path: Path) -> Path:
    plt = _pyplot()
    families = sorted({r["family"] for r in records})
    mags = sorted({float(r["ic_magnitude"]) for r in records})
    rate = np.full((len(families), len(mags)), np.nan)
    for i, f in enumerate(families):
        for j, M in enumerate(mags):
            sel = [r for r in records if r["family"] == f and float(r["ic_magnitude"]) == M]
            if sel:
                rate[i, j] = sum(r["converged"] for r in sel) / len(sel)
    fig, ax = plt.subplots(figsize=(1.6 * len(mags) + 3, 0.6 * len(families) + 1.8))
    im = ax.imshow(rate, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    for i in range(len(families)):
        for j in range(len(mags)):
            if np.isfinite(rate[i, j]):
                ax.text(j, i, f"{100 * rate[i, j]:.0f}%", ha="center", va="center")
    ax.set_xticks(range(len(mags)), [f"{M:g}" for M in mags])
    ax.set_yticks(range(len(families)), families)
    ax.set_xlabel("initial-condition magnitude")
    ax.set_title("success rate")
    fig.colorbar(im, ax=ax, fraction=0.05)
    return _save(fig, path)


def _fig_distribution(records: list[dict[str, Any]], path: Path) -> Path:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    values = _finite([r["settling_time"] for r in records if r["converged"]])
    if values:
        lo, hi = max(min(values), 1e-3), max(values)
        bins = np.logspace(np.log10(lo), np.log10(hi * 1.0001), 30) if hi > lo else 10
        for family in sorted({r["family"] for r in records}):
            fam = _finite(
                [r["settling_time"] for r in records if r["converged"] and r["family"] == family]
            )
            if fam:
                ax.hist(fam, bins=bins, alpha=0.5, label=family)
        ax.set_xscale("log")
        ax.legend(fontsize="small")
    ax.set_xlabel("settling time")
    ax.set_ylabel("runs")
    ax.set_title("distribution of settling times")
    return _save(fig, path)


#: Each deployment axis: its label and the file of its margin figure.
_AXES = {
    "sampling_period": ("sampling-period", "sampling_margin_vs_n.png"),
    "input_delay": ("input-delay", "input_delay_margin_vs_n.png"),
    "communication_delay": ("communication-delay", "communication_delay_margin_vs_n.png"),
    "link_failure": ("link-failure", "link_failure_margin_vs_n.png"),
}


def grid_margins(
    records: list[dict[str, Any]], axis: str = "sampling_period"
) -> list[tuple[str, int, float, float]]:
    """Per family and size, on the campaign's grid of the deployment ``axis``: the largest
    value up to which every run converged (nan: not even the smallest), and the smallest
    at which some run did not (inf: none did not). Runs without the axis are left out."""
    cells: dict[tuple[str, int], dict[float, list[bool]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if r.get(axis) is not None:
            cells[(r["family"], int(r["n_agents"]))][float(r[axis])].append(bool(r["converged"]))
    out = []
    for (family, N), by_value in sorted(cells.items()):
        margin, failing = math.nan, math.inf
        for v in sorted(by_value):
            if not all(by_value[v]):
                failing = v
                break
            margin = v
        out.append((family, N, margin, failing))
    return out


def _fig_margins(margins: list[tuple[str, int, float, float]], label: str, path: Path) -> Path:
    """A deployment margin against N per family: a scale-free margin is flat."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for family in sorted({m[0] for m in margins}):
        rows = [m for m in margins if m[0] == family]
        ax.plot([m[1] for m in rows], [m[2] for m in rows], "o-", label=family)
    ax.set_xscale("log")
    if all(m[2] > 0 for m in margins if math.isfinite(m[2])):
        ax.set_yscale("log")
    ax.set_xlabel("agents N")
    ax.set_ylabel(f"{label} margin (grid)")
    ax.legend()
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    plt = _pyplot()
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


_FAMILY_HEADER = [
    "family",
    "runs",
    "converged",
    "median settling time",
    "worst settling time",
    "worst estimated error",
    "sizes N",
]


def _family_rows(records: list[dict[str, Any]]) -> list[list[str]]:
    rows = []
    for family in sorted({r["family"] for r in records}):
        sel = [r for r in records if r["family"] == family]
        ok = [r for r in sel if r["converged"]]
        st = _finite([r["settling_time"] for r in ok])
        acc = _finite([r.get("accuracy") for r in sel])
        rows.append(
            [
                family,
                str(len(sel)),
                f"{100 * len(ok) / len(sel):.1f}%",
                f"{np.median(st):.4g}" if st else "–",
                f"{max(st):.4g}" if st else "–",
                f"{max(acc):.1e}" if acc else "–",
                ", ".join(str(n) for n in sorted({r["n_agents"] for r in sel})),
            ]
        )
    return rows


def _table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


#: The report's figures, in the order they appear (the margins only for the deployment
#: axes a campaign sweeps).
_FIGURES = (
    "settling_time_vs_n.png",
    "success_rate.png",
    "settling_time_distribution.png",
    *(name for _, name in _AXES.values()),
)


def report(campaign: Campaign | str | Path, *, out: str | Path | None = None) -> Path:
    """Write the figures and ``report.html`` for a campaign; return the HTML's path.

    Parameters
    ----------
    campaign : Campaign or path
        A campaign (from :func:`sweep`) or its results folder.
    out : path, optional
        Where to write (default ``<results folder>/report``).
    """
    camp = campaign if isinstance(campaign, Campaign) else open_campaign(campaign)
    folder = check_writable_folder(
        out if out is not None else camp.folder / "report",
        what="the report folder",
        files=("report.html", *_FIGURES),
    )
    records = camp.records()
    figures = [
        (
            "Settling time against N",
            _fig_settling_vs_n(records, folder / _FIGURES[0]),
        ),
        (
            "Success rate per family and initial-condition magnitude",
            _fig_success(records, folder / _FIGURES[1]),
        ),
        (
            "Distribution of settling times",
            _fig_distribution(records, folder / _FIGURES[2]),
        ),
    ]
    margin_html = ""
    for axis, (label, name) in _AXES.items():
        margins = grid_margins(records, axis)
        if not margins:
            continue
        figures.append(
            (
                f"{label.capitalize()} margin against N: the largest value of the sweep up to "
                "which every run converged",
                _fig_margins(margins, label, folder / name),
            )
        )
        rows = [[f, str(N), f"{m:g}", f"{x:g}"] for f, N, m, x in margins]
        margin_html += f"<h2>{label.capitalize()} margins</h2>" + _table(
            ["family", "N", "margin (every run converged)", "first value with a failure"], rows
        )
    failed = [r for r in records if not r["converged"]]
    images = "".join(
        f'<figure><img alt="{html.escape(title)}" src="data:image/png;base64,'
        f'{base64.b64encode(p.read_bytes()).decode()}"><figcaption>{html.escape(title)}</figcaption></figure>'
        for title, p in figures
    )
    fail_rows = [[r["key"], str(r["status"]), str(r["message"] or "")[:200]] for r in failed[:200]]
    counts = ", ".join(f"{k}: {v}" for k, v in sorted(camp.counts.items()))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>scalesync campaign {html.escape(camp.spec.name)}</title>
<style>
body {{ font-family: sans-serif; max-width: 1000px; margin: 2em auto; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
td, th {{ border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; }}
figure {{ margin: 1.5em 0; }} img {{ max-width: 100%; }}
</style></head>
<body>
<h1>Campaign {html.escape(camp.spec.name)}</h1>
<p>{sum(camp.counts.values())} of {camp.n_runs} runs stored ({html.escape(counts)}).
Tolerance {camp.spec.simulation["tol"]:g} on the relative synchronization error; initial
entries ±U(M/10, M) for magnitude M; ρ ∈ {{{", ".join(f"{r:g}" for r in camp.spec.rhos)}}}.</p>
<h2>Per family</h2>
{_table(_FAMILY_HEADER, _family_rows(records))}
{margin_html}
<h2>Figures</h2>
{images}
<h2>Runs that did not converge ({len(failed)})</h2>
{_table(["run", "status", "message"], fail_rows) if fail_rows else "<p>None.</p>"}
<script>
window.addEventListener("load", function () {{
  var shown = Array.prototype.filter.call(document.images,
    function (i) {{ return i.naturalWidth > 0; }});
  document.body.setAttribute("data-figures-shown", String(shown.length));
}});
</script>
</body></html>
"""
    path = folder / "report.html"
    with atomic_path(path, suffix=".html") as tmp:
        tmp.write_text(page)
    return path
