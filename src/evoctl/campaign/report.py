"""The report of a campaign (``evoctl sweep-report``): statistics, figures and an HTML page.

Every estimate says how far to trust it:

- shares (the runs that stay within the tracking envelope, adapt within 15 s, beat the LQR+I
  baseline on every segment) come with the Wilson score interval at 95 %
  (Brown, Cai and DasGupta, Statistical Science 16 (2001) 101-133), from
  :func:`scipy.stats.binomtest`;
- medians come with a bootstrap 95 % interval (BCa, or the percentile interval where BCa is
  degenerate, e.g. heavily tied values), seeded, from :func:`scipy.stats.bootstrap`;
- the page states how many samples a share would need to be known to +-0.05 with 95 %
  confidence by the additive Chernoff (Hoeffding) bound ``N >= ln(2/delta) / (2 eps^2)``
  (Tempo, Calafiore and Dabbene, Randomized Algorithms for Analysis and Control of Uncertain
  Systems, Springer 2013).

Files written to ``DIR/report`` (or ``--out``): ``index.html`` (self-contained),
``stats.json``, ``distributions.png``, ``robustness_map.png`` (when two keys vary),
``segments.png`` (with the baseline).
"""

from __future__ import annotations

import io
import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from evoctl.campaign.store import RESULTS_FILE, read_campaign
from evoctl.errors import DataFileError
from evoctl.report.html import FigureEntry, Table, render_report

__all__ = [
    "ADAPT_WITHIN_S",
    "SweepReport",
    "build_sweep_report",
    "campaign_stats",
    "chernoff_samples",
    "median_ci",
    "wilson_ci",
]

ADAPT_WITHIN_S = 15.0
"""A run adapts when every plant change's adaptation latency is at most this long (s)."""

_CONFIDENCE = 0.95
_RUN_STATUSES = ("ok", "fault")


@dataclass(frozen=True)
class SweepReport:
    """What :func:`build_sweep_report` wrote."""

    out_dir: Path
    html: Path
    files: tuple[Path, ...]
    warnings: tuple[str, ...]
    stats: dict[str, Any]
    """The statistics (also in ``stats.json``)."""


def wilson_ci(k: int, n: int, confidence: float = _CONFIDENCE) -> tuple[float, float]:
    """Return the Wilson score interval of a proportion ``k / n``; (nan, nan) for ``n = 0``."""
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def median_ci(
    x: np.ndarray, confidence: float = _CONFIDENCE, seed: int = 0
) -> tuple[float, float, float]:
    """Return the median of the finite ``x`` and its bootstrap interval (BCa, else percentile).

    Returns
    -------
    (median, low, high)
        NaN where there are no values; the interval is NaN for fewer than 2 values.
    """
    from scipy.stats import bootstrap

    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    med = float(np.median(x))
    if x.size < 2 or np.all(x == x[0]):
        return (med, med if x.size > 1 else math.nan, med if x.size > 1 else math.nan)
    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = bootstrap(
                (x,),
                np.median,
                confidence_level=confidence,
                n_resamples=2000,
                method=method,
                rng=np.random.default_rng(seed),
            )
        lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(lo) and math.isfinite(hi):
            return (med, lo, hi)
    return (med, math.nan, math.nan)


def chernoff_samples(eps: float = 0.05, delta: float = 0.05) -> int:
    """Return the samples for ``|p_hat - p| <= eps`` at confidence ``1 - delta`` (Chernoff)."""
    return math.ceil(math.log(2.0 / delta) / (2.0 * eps**2))


def _share(mask: np.ndarray, valid: np.ndarray) -> dict[str, Any]:
    n = int(np.count_nonzero(valid))
    k = int(np.count_nonzero(mask & valid))
    lo, hi = wilson_ci(k, n)
    return {"k": k, "n": n, "share": k / n if n else math.nan, "ci95": [lo, hi]}


def _col(cols: dict[str, list[Any]], name: str, n: int) -> np.ndarray:
    if name not in cols:
        return np.full(n, np.nan)
    return np.array([np.nan if v is None else v for v in cols[name]], dtype=np.float64)


def campaign_stats(cols: dict[str, list[Any]], meta: dict[str, Any]) -> dict[str, Any]:
    """Return the campaign's statistics from its result columns.

    Parameters
    ----------
    cols : dict
        ``results.parquet`` as ``{column: list}``.
    meta : dict
        ``campaign.json``.

    Returns
    -------
    dict
        ``cells``, ``status`` counts, ``shares`` (k, n, share, Wilson ci95) and ``medians``
        (median, bootstrap ci95, n) as in docs/campaigns.md.
    """
    status = np.array(cols.get("status", []), dtype=object)
    n = status.size
    ran = np.isin(status, _RUN_STATUSES)
    ok = status == "ok"
    n_seg = len(meta.get("segments", []))
    fallback = _col(cols, "fallback_engagements", n)
    latency = _col(cols, "adaptation_latency_s", n)
    beats = _col(cols, "segments_beating_lqri", n)
    within = ok & (fallback == 0)
    adapts = latency <= ADAPT_WITHIN_S
    beat_all = beats == n_seg
    shares: dict[str, Any] = {
        "failed": _share(np.isin(status, ("error", "crashed")), np.ones(n, bool)),
        "within_envelope": _share(within, ran),
    }
    has_latency = ran & np.isfinite(latency)
    if has_latency.any():
        shares["adapts_within_15s"] = _share(adapts, has_latency)
    has_base = ran & np.isfinite(beats)
    if has_base.any():
        shares["beats_lqri_every_segment"] = _share(beat_all, has_base)
        both = within & beat_all & (adapts | ~np.isfinite(latency))
        shares["all_of_these"] = _share(both, has_base)
    medians = {}
    for name in ("adaptation_latency_s", "itae_ratio", "model_error", "run_wall_time_s"):
        values = _col(cols, name, n)[ran]
        med, lo, hi = median_ci(values)
        medians[name] = {"median": med, "ci95": [lo, hi], "n": int(np.isfinite(values).sum())}
    counts = {s: int(np.count_nonzero(status == s)) for s in sorted(set(status.tolist()))}
    return {
        "cells": int(n),
        "cells_in_spec": int(meta.get("cells", n)),
        "status": counts,
        "shares": shares,
        "medians": medians,
        "chernoff_n_eps0.05_delta0.05": chernoff_samples(),
        "adapt_within_s": ADAPT_WITHIN_S,
    }


# --- figures ------------------------------------------------------------------------------------


def _png(fig: Figure) -> bytes:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _hist(ax: Any, x: np.ndarray, title: str, xlabel: str, log: bool = False) -> None:
    x = x[np.isfinite(x)]
    if log:
        x = x[x > 0]
    if x.size == 0:
        ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
    else:
        if log and x.max() > x.min():
            bins: Any = np.logspace(np.log10(x.min()), np.log10(x.max()), 30)
            ax.set_xscale("log")
        else:
            bins = 30
        ax.hist(x, bins=bins, color="tab:blue", alpha=0.8)
        ax.axvline(float(np.median(x)), color="k", ls="--", lw=1, label="median")
        ax.legend(fontsize=8)
    ax.set_title(f"{title} (n={x.size})", fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("cells")


def _distributions(cols: dict[str, list[Any]], ran: np.ndarray) -> Figure:
    n = ran.size
    fig = Figure(figsize=(13, 3.8), layout="constrained")
    axes = fig.subplots(1, 3)
    _hist(axes[0], _col(cols, "adaptation_latency_s", n)[ran], "Adaptation latency", "s")
    ratio = _col(cols, "itae_ratio", n)[ran]
    _hist(axes[1], ratio, "ITAE ratio to LQR+I", "ITAE / ITAE(LQR+I)", log=True)
    if np.isfinite(ratio).any():
        axes[1].axvline(1.0, color="tab:red", lw=1)
    _hist(axes[2], _col(cols, "model_error", n)[ran], "Final model error", "max relative error")
    return fig


def _axis_values(x: np.ndarray) -> tuple[np.ndarray, list[str], np.ndarray]:
    """Bin index per cell, labels and centres: the values themselves when few, else 6 bins."""
    finite = np.isfinite(x)
    values = np.unique(x[finite])
    if values.size <= 12:
        idx = np.full(x.size, -1)
        idx[finite] = np.searchsorted(values, x[finite])
        return idx, [f"{v:.3g}" for v in values], values
    edges = np.linspace(values[0], values[-1], 7)
    idx = np.full(x.size, -1)
    idx[finite] = np.clip(np.searchsorted(edges, x[finite], side="right") - 1, 0, 5)
    centres = 0.5 * (edges[:-1] + edges[1:])
    return idx, [f"{a:.3g}-{b:.3g}" for a, b in zip(edges[:-1], edges[1:], strict=True)], centres


def _map_keys(cols: dict[str, list[Any]], meta: dict[str, Any]) -> list[str]:
    """Two numeric keys with at least two values each: grid keys first."""
    out = []
    for key in list(meta.get("grid_keys", [])) + list(meta.get("random_keys", [])):
        try:
            x = np.array(cols[key], dtype=np.float64)
        except (TypeError, ValueError, KeyError):
            continue
        if np.unique(x[np.isfinite(x)]).size >= 2:
            out.append(key)
    return out[:2]


def _robustness_map(
    cols: dict[str, list[Any]], ran: np.ndarray, kx: str, ky: str
) -> tuple[Figure, dict[str, Any]]:
    n = ran.size
    ratio = _col(cols, "itae_ratio", n)
    ix, lx, _ = _axis_values(np.array(cols[kx], dtype=np.float64))
    iy, ly, _ = _axis_values(np.array(cols[ky], dtype=np.float64))
    med = np.full((len(ly), len(lx)), np.nan)
    count = np.zeros((len(ly), len(lx)), dtype=int)
    for a in range(len(lx)):
        for b in range(len(ly)):
            sel = ran & (ix == a) & (iy == b) & np.isfinite(ratio)
            count[b, a] = int(sel.sum())
            if count[b, a]:
                med[b, a] = float(np.median(ratio[sel]))
    fig = Figure(figsize=(1.2 * len(lx) + 3.5, 0.8 * len(ly) + 2.5), layout="constrained")
    ax = fig.subplots()
    finite = med[np.isfinite(med)]
    span = float(np.max(np.abs(np.log10(finite)))) if finite.size else 1.0
    span = max(span, 0.05)
    im = ax.imshow(
        np.log10(med), origin="lower", cmap="RdYlGn_r", vmin=-span, vmax=span, aspect="auto"
    )
    for a in range(len(lx)):
        for b in range(len(ly)):
            text = f"{med[b, a]:.2f}\nn={count[b, a]}" if count[b, a] else "n=0"
            ax.text(a, b, text, ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(lx)), lx, rotation=30, fontsize=8)
    ax.set_yticks(range(len(ly)), ly, fontsize=8)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    ax.set_title("Median ITAE ratio to LQR+I (< 1: better than the baseline)", fontsize=10)
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("log10 median ratio")
    table = {"x": kx, "y": ky, "x_labels": lx, "y_labels": ly, "median": med.tolist()}
    return fig, table


def _segments_figure(
    cols: dict[str, list[Any]], ran: np.ndarray, segs: list[dict[str, Any]]
) -> tuple[Figure, list[dict[str, Any]]]:
    n = ran.size
    rows = []
    for i, seg in enumerate(segs):
        ours = _col(cols, f"seg{i}_itae_pitch", n) + _col(cols, f"seg{i}_itae_yaw", n)
        base = _col(cols, f"seg{i}_lqri_itae_pitch", n) + _col(cols, f"seg{i}_lqri_itae_yaw", n)
        valid = ran & np.isfinite(ours) & np.isfinite(base)
        s = _share(ours < base, valid)
        rows.append({"segment": seg["name"], "t0": seg["t0"], **s})
    fig = Figure(figsize=(max(6.0, 0.6 * len(rows) + 3), 4), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(rows))
    share = np.array([r["share"] for r in rows], dtype=np.float64)
    lo = np.array([r["ci95"][0] for r in rows], dtype=np.float64)
    hi = np.array([r["ci95"][1] for r in rows], dtype=np.float64)
    ax.bar(x, share, color="tab:blue", alpha=0.8)
    ax.errorbar(x, share, yerr=[share - lo, hi - share], fmt="none", ecolor="k", capsize=3)
    ax.set_xticks(x, [f"{r['t0']:g} s" for r in rows], rotation=45, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("share of runs beating LQR+I")
    ax.set_xlabel("segment start")
    ax.set_title("Per segment: ITAE below the LQR+I baseline (Wilson 95 % intervals)", fontsize=10)
    return fig, rows


# --- the page -----------------------------------------------------------------------------------


def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def build_sweep_report(directory: str | Path, out: str | Path | None = None) -> SweepReport:
    """Write the statistics, figures and ``index.html`` of a campaign directory.

    Parameters
    ----------
    directory : str or Path
        The campaign directory (``campaign.json``, ``results.parquet``).
    out : str or Path, optional
        Output directory; ``directory/report`` by default.

    Returns
    -------
    SweepReport

    Raises
    ------
    DataFileError
        If the directory holds no campaign or no results.
    """
    d = Path(directory)
    meta = read_campaign(d)
    path = d / RESULTS_FILE
    if not path.is_file():
        raise DataFileError(f"{str(d)!r} has no {RESULTS_FILE}: run `evoctl sweep` first")
    try:
        cols = pq.read_table(path).to_pydict()
    except OSError as exc:
        raise DataFileError(f"cannot read {str(path)!r}: {exc}") from None
    out_dir = Path(out) if out is not None else d / "report"
    out_dir.mkdir(parents=True, exist_ok=True)
    stats = campaign_stats(cols, meta)
    status = np.array(cols["status"], dtype=object)
    ran = np.isin(status, _RUN_STATUSES)
    notes: list[str] = []
    if stats["cells"] < stats["cells_in_spec"]:
        notes.append(
            f"{stats['cells']} of the spec's {stats['cells_in_spec']} cells have results: "
            "the campaign is incomplete (run `evoctl sweep` again to resume)"
        )
    if not ran.any():
        notes.append("no cell produced a run: the figures are empty")
    figures: list[FigureEntry] = []
    figures.append(
        FigureEntry(
            "distributions.png",
            "Distributions over the runs: adaptation latency after plant changes (longest per "
            "run), total ITAE relative to the LQR+I baseline on the same unit and scenario (log "
            "scale, red line: equal), and the final model's largest relative parameter error "
            "against the true linearisation at the end of the run.",
            _png(_distributions(cols, ran)),
        )
    )
    keys = _map_keys(cols, meta)
    if len(keys) == 2 and meta.get("baseline", True):
        fig, table = _robustness_map(cols, ran, keys[0], keys[1])
        stats["robustness_map"] = table
        figures.append(
            FigureEntry(
                "robustness_map.png",
                f"Robustness map: median ITAE ratio to LQR+I over {keys[0]} and {keys[1]} "
                "(numbers: median and cells per tile; green is better than the baseline).",
                _png(fig),
            )
        )
    else:
        notes.append("no robustness map: it needs two numeric keys with two values or more")
    if meta.get("baseline", True) and meta.get("segments"):
        fig, seg_rows = _segments_figure(cols, ran, meta["segments"])
        stats["segments"] = seg_rows
        figures.append(
            FigureEntry(
                "segments.png",
                "Share of runs whose ITAE (pitch + yaw) is below the LQR+I baseline's, per "
                "scenario segment.",
                _png(fig),
            )
        )
    files: list[Path] = []
    for f in figures:
        p = out_dir / f.file_name
        p.write_bytes(f.png)
        files.append(p)

    share_rows = tuple(
        (
            name,
            str(s["k"]),
            str(s["n"]),
            _fmt(s["share"]),
            f"{_fmt(s['ci95'][0])} - {_fmt(s['ci95'][1])}",
        )
        for name, s in stats["shares"].items()
    )
    median_rows = tuple(
        (name, _fmt(m["median"]), f"{_fmt(m['ci95'][0])} - {_fmt(m['ci95'][1])}", str(m["n"]))
        for name, m in stats["medians"].items()
    )
    keys_all = list(meta.get("keys", []))
    fail_rows = []
    for i, st in enumerate(cols["status"]):
        if st == "ok":
            continue
        message = cols["error"][i] or cols.get("fault", [None] * len(status))[i] or ""
        fail_rows.append(
            (
                str(cols["cell_index"][i]),
                str(cols["seed"][i]),
                ", ".join(f"{k}={_fmt(cols[k][i])}" for k in keys_all),
                st,
                str(message).splitlines()[0][:200] if message else "",
            )
        )
    chernoff = stats["chernoff_n_eps0.05_delta0.05"]
    tables = [
        Table(
            "Shares of runs (Wilson 95 % intervals)",
            ("quantity", "k", "n", "share", "95 % interval"),
            share_rows,
            "within_envelope: the supervisor never handed over to the fallback and the run "
            "completed; adapts_within_15s: every plant change's adaptation latency <= 15 s; "
            "beats_lqri_every_segment: ITAE (pitch + yaw) below LQR+I's on every segment; "
            f"all_of_these: the three together. A share known to +-0.05 at 95 % confidence "
            f"needs n >= {chernoff} (additive Chernoff bound).",
        ),
        Table(
            "Medians (bootstrap 95 % intervals)",
            ("quantity", "median", "95 % interval", "n"),
            median_rows,
            "BCa bootstrap, 2000 resamples, seeded; the percentile interval where BCa is "
            "degenerate.",
        ),
        Table(
            "Failures and faults",
            ("cell", "seed", "values", "status", "error"),
            tuple(fail_rows),
            "error: the cell raised (the traceback is in results.parquet); crashed: its worker "
            "died; fault: the loop latched a fault and the run ended early.",
        ),
    ]
    facts = [
        ("scenario", str(meta.get("scenario"))),
        ("duration", f"{meta.get('duration')} s"),
        ("cells", f"{stats['cells']} of {stats['cells_in_spec']}"),
        ("status", ", ".join(f"{k}: {v}" for k, v in stats["status"].items())),
        ("keys", ", ".join(keys_all) or "(seeds only)"),
        ("evoctl", str(meta.get("evoctl"))),
    ]
    page = render_report(
        title=f"Campaign: {meta.get('scenario')}",
        facts=facts,
        warnings=notes,
        figures=figures,
        tables=tables,
    )
    html_path = out_dir / "index.html"
    html_path.write_text(page, encoding="utf-8")
    stats_path = out_dir / "stats.json"
    stats = _clean(stats)
    stats_path.write_text(json.dumps(stats, indent=2) + "\n")
    files += [html_path, stats_path]
    return SweepReport(out_dir, html_path, tuple(files), tuple(notes), stats)


def _clean(x: Any) -> Any:
    """JSON-ready: numpy scalars to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.integer | np.floating):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
