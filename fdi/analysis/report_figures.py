"""The dataset report's figures, drawn from its tables (:mod:`fdi.analysis.report_tables`).

Each figure is written as PNG and SVG (``<name>.png``, ``<name>.svg``); a figure
whose table is empty (no faults, or no fault-free runs) is not drawn:

- ``detection``: detection probability against fault size, one panel per fault
  type (log size axis in the type's unit), one colour per detector and one line
  style per joint, with Wilson 95 % bars; types without a size in a last panel;
- ``delay_cdf``: share of the faults detected within a delay, per detector and
  fault class;
- ``roc``: detection probability against false alarms per hour over the threshold
  sweep, per detector and fault class, the calibrated threshold marked;
- ``mdf``: the sizes at 50 % (circle) and 95 % (triangle) detection per type and joint;
- ``confusion``: isolation counts, class × class and joint × joint, shaded by the
  share of the true row; the structurally non-isolable cells hatched;
- ``false_alarms``: false alarms per hour at the calibrated threshold with the
  exact Poisson 95 % interval, per detector.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fdi._output import replacing
from fdi.analysis.joint_order import joints_in_order
from fdi.analysis.report_tables import size_unit
from fdi.records import NO_JOINT

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["FIGURES", "draw", "save_figure", "write_figures"]

#: The figures, in the order the report shows them.
FIGURES = ("detection", "delay_cdf", "roc", "mdf", "confusion", "false_alarms")
_STYLES = ("-", "--", ":", "-.")
#: Text as text in the SVG, and one font size the margins (in inches) are laid out for.
_RC: dict[Any, Any] = {"svg.fonttype": "none", "font.size": 9}


def write_figures(tables: dict[str, pd.DataFrame], out: Path) -> dict[str, tuple[Path, Path]]:
    """Draw every figure that has data; write each as PNG and SVG into ``out``.

    Returns:
        Figure name -> (PNG path, SVG path), in :data:`FIGURES` order.
    """
    written = {}
    for name in FIGURES:
        fig = draw(name, tables)
        if fig is not None:
            written[name] = save_figure(fig, out / name)
    return written


def save_figure(fig: Figure, stem: Path) -> tuple[Path, Path]:
    """Write ``fig`` as ``<stem>.png`` and ``<stem>.svg`` (text as text), each written whole."""
    import matplotlib

    png, svg = stem.with_suffix(".png"), stem.with_suffix(".svg")
    with matplotlib.rc_context(_RC):
        with replacing(png) as tmp:
            fig.savefig(tmp, format="png", dpi=fig.dpi)
        with replacing(svg) as tmp:
            fig.savefig(tmp, format="svg")
    return png, svg


def draw(name: str, tables: dict[str, pd.DataFrame]) -> Figure | None:
    """One figure of :data:`FIGURES` (``None`` when its table is empty)."""
    import matplotlib

    with matplotlib.rc_context(_RC):
        return _DRAW[name](tables)


def _colours(names: list[str]) -> dict[str, Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def _figure(
    ncols: int, nrows: int, aw: float, ah: float, **margins: float
) -> tuple[Figure, np.ndarray]:
    """A figure of ``nrows x ncols`` axes of ``aw x ah`` inches, every margin in inches.

    ``margins`` replaces any of ``left`` 0.75, ``bottom`` 0.55, ``top`` 0.85,
    ``right`` 0.2, ``wgap`` 0.75 and ``hgap`` 0.75.
    """
    from fdi.analysis._canvas import inch_grid

    m: dict[str, Any] = dict(left=0.75, bottom=0.55, top=0.85, right=0.2, wgap=0.75, hgap=0.75)
    m.update(margins)
    width = m["left"] + m["right"] + ncols * aw + (ncols - 1) * m["wgap"]
    height = m["bottom"] + m["top"] + nrows * ah + (nrows - 1) * m["hgap"]
    return inch_grid(width, height, nrows, ncols, aw, ah, **m)


def _grid(n: int, ncols: int, w: float = 2.6, h: float = 1.8) -> tuple[Figure, np.ndarray]:
    ncols = max(1, min(ncols, n))
    fig, axes = _figure(ncols, math.ceil(n / ncols), w, h)
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat


def _legend(fig: Figure, handles: list[Any], labels: list[str], ncols: int = 6) -> None:
    fig.legend(handles, labels, loc="upper center", ncols=min(ncols, len(labels)), frameon=False)


def _detection(tables: dict[str, pd.DataFrame]) -> Figure | None:
    from matplotlib.lines import Line2D

    det = tables["detection"]
    if not len(det):
        return None
    sizes = det["size"].astype(float)
    sized, unsized = det[np.isfinite(sizes)], det[~np.isfinite(sizes)]
    types = list(dict.fromkeys(sized["type"]))
    detectors = list(dict.fromkeys(det["detector"]))
    joints = joints_in_order(det["joint"])
    colour = _colours(detectors)
    fig, axes = _grid(len(types) + (1 if len(unsized) else 0), 4)
    for ax, kind in zip(axes, types, strict=False):
        grp = sized[sized["type"] == kind]
        for (d, j), g in grp.groupby(["detector", "joint"], sort=False):
            g = g.sort_values("size")
            x, p = g["size"].to_numpy(float), g["probability"].to_numpy(float)
            # bars from the interval (>= 0: the Wilson bound of p = 1 may round below 1)
            err = np.vstack([p - g["lower"].to_numpy(float), g["upper"].to_numpy(float) - p])
            err = np.clip(err, 0.0, None)
            style = _STYLES[joints.index(j) % len(_STYLES)]
            ax.errorbar(
                x, p, yerr=err, color=colour[d], ls=style,
                marker="o", ms=3, lw=1.2, capsize=2, elinewidth=0.7,
            )  # fmt: skip
            if "probability_any" in g:  # detected at all, beside the deadline's curve
                ax.plot(x, g["probability_any"].to_numpy(float), color=colour[d], ls=style,
                        lw=0.6, alpha=0.5, marker="x", ms=3)  # fmt: skip
        if (grp["size"] > 0).all() and grp["size"].max() > 10 * grp["size"].min():
            ax.set_xscale("log")
        unit = size_unit(kind)
        ax.set_title(kind, fontsize=9)
        ax.set_xlabel(f"size ({unit})" if unit else "size")
        ax.set_ylabel("P(detected in time)")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    if len(unsized):
        ax = axes[len(types)]
        kinds = list(dict.fromkeys(unsized["type"]))
        width = 0.8 / len(detectors)
        for i, d in enumerate(detectors):
            g = unsized[unsized["detector"] == d].groupby("type")[["in_time", "n"]].sum()
            g = g.reindex(kinds)
            p = (g["in_time"] / g["n"]).to_numpy(float)
            ax.bar(np.arange(len(kinds)) + (i - (len(detectors) - 1) / 2) * width, p, width,
                   color=colour[d])  # fmt: skip
        ax.set_xticks(np.arange(len(kinds)), kinds, rotation=30, ha="right", fontsize=7)
        ax.set_title("types without a size", fontsize=9)
        ax.set_ylabel("P(detected in time)")
        ax.set_ylim(0, 1.03)
    handles = [Line2D([], [], color=colour[d], lw=2) for d in detectors]
    labels = list(detectors)
    if len(joints) > 1:
        handles += [Line2D([], [], color="k", ls=_STYLES[i % 4]) for i in range(len(joints))]
        labels += [f"joint {j}" if j != NO_JOINT else "no joint" for j in joints]
    handles.append(Line2D([], [], color="k", lw=0.6, alpha=0.5, marker="x", ms=3))
    labels.append("detected at all")
    _legend(fig, handles, labels)
    return fig


def _delay_cdf(tables: dict[str, pd.DataFrame]) -> Figure | None:
    cdf = tables["delay_cdf"]
    if not len(cdf):
        return None
    detectors = list(dict.fromkeys(cdf["detector"]))
    classes = sorted(set(cdf["fault_class"]))
    colour = _colours(classes)
    fig, axes = _grid(len(detectors), 3)
    for ax, d in zip(axes, detectors, strict=False):
        for c, g in cdf[cdf["detector"] == d].groupby("fault_class"):
            x = np.r_[0.0, g["delay"].to_numpy(float)] * 1e3
            y = np.r_[0.0, g["cdf"].to_numpy(float)]
            ax.step(x, y, where="post", color=colour[c], lw=1.4)
        ax.set_title(d, fontsize=9)
        ax.set_xlabel("detection delay (ms)")
        ax.set_ylabel("share detected")
        ax.set_ylim(0, 1.03)
        ax.grid(alpha=0.3)
    from matplotlib.lines import Line2D

    _legend(fig, [Line2D([], [], color=colour[c], lw=2) for c in classes], classes)
    return fig


def _roc(tables: dict[str, pd.DataFrame]) -> Figure | None:
    roc = tables["roc"]
    if not len(roc) or "false_alarms_per_hour" not in roc:
        return None
    roc = roc[np.isfinite(roc["false_alarms_per_hour"].astype(float))]
    if not len(roc):
        return None
    detectors = list(dict.fromkeys(roc["detector"]))
    classes = sorted(set(roc["fault_class"]))
    colour = _colours(classes)
    fig, axes = _grid(len(detectors), 3)
    for ax, d in zip(axes, detectors, strict=False):
        for c, g in roc[roc["detector"] == d].groupby("fault_class"):
            g = g.sort_values("factor", ascending=False)
            fa, p = g["false_alarms_per_hour"].to_numpy(float), g["probability"].to_numpy(float)
            ax.plot(fa, p, color=colour[c], marker=".", lw=1.3)
            at = np.isclose(g["factor"].to_numpy(float), 1.0)
            ax.plot(fa[at], p[at], "o", mfc="none", mec=colour[c], ms=7)
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set_xlim(left=0)
        ax.set_title(d, fontsize=9)
        ax.set_xlabel("false alarms per hour (1/h)")
        ax.set_ylabel("P(detected in time)")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour[c], lw=2) for c in classes]
    handles.append(Line2D([], [], ls="", marker="o", mfc="none", mec="k"))
    _legend(fig, handles, [*classes, "calibrated threshold"])
    return fig


def _mdf(tables: dict[str, pd.DataFrame]) -> Figure | None:
    mdf = tables["mdf"]
    if not len(mdf) or not np.isfinite(mdf[["size_50", "size_95"]].astype(float)).any().any():
        return None
    types = list(dict.fromkeys(mdf["type"]))
    detectors = list(dict.fromkeys(mdf["detector"]))
    colour = _colours(detectors)
    fig, axes = _grid(len(types), 4, h=2.2)
    for ax, kind in zip(axes, types, strict=False):
        grp = mdf[mdf["type"] == kind]
        joints = joints_in_order(grp["joint"])
        off = np.linspace(-0.25, 0.25, len(detectors)) if len(detectors) > 1 else np.zeros(1)
        for i, d in enumerate(detectors):
            g = grp[grp["detector"] == d]
            y = np.array([joints.index(j) for j in g["joint"]]) + off[i]
            for col, marker, ms in (("size_50", "o", 4), ("size_95", "^", 5)):
                # reached already at the smallest size: an upper bound, drawn as "<"
                below = (
                    (g[f"{col}_where"] == "below_grid").to_numpy()
                    if f"{col}_where" in g
                    else (np.zeros(len(g), dtype=bool))
                )
                x = g[col].to_numpy(float)
                ax.plot(x[~below], y[~below], marker, color=colour[d], ms=ms, ls="")
                ax.plot(x[below], y[below], "<", color=colour[d], ms=ms, ls="")
        ax.set_yticks(range(len(joints)), [str(j) if j != NO_JOINT else "tool" for j in joints])
        ax.set_ylim(-0.6, len(joints) - 0.4)
        vals = grp[["size_50", "size_95"]].to_numpy(float)
        vals = vals[np.isfinite(vals)]
        if vals.size and (vals > 0).all() and vals.max() > 10 * vals.min():
            ax.set_xscale("log")
        unit = size_unit(kind)
        ax.set_title(kind, fontsize=9)
        ax.set_xlabel(f"size ({unit})" if unit else "size")
        ax.grid(alpha=0.3, axis="x")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour[d], lw=2) for d in detectors]
    handles += [Line2D([], [], ls="", marker=m, color="k") for m in ("o", "^", "<")]
    labels = [*detectors, "50 % in time", "95 % in time", "≤ s_min"]
    _legend(fig, handles, labels, ncols=4)
    return fig


def _confusion(tables: dict[str, pd.DataFrame]) -> Figure | None:
    parts = [(a, tables[f"confusion_{a}"]) for a in ("class", "joint")]
    parts = [(a, t) for a, t in parts if len(t)]
    if not parts:
        return None
    # room for the class names left of each panel and under it, and for the note
    fig, axes = _figure(len(parts), 1, 3.8, 3.0, left=1.5, bottom=1.4, top=0.4, wgap=1.7)
    for ax, (axis, t) in zip(axes.ravel(), parts, strict=True):
        if axis == "joint":  # the table's joint order, "none" last
            rows = joints_in_order(t["true"])
            cols = joints_in_order([*rows, *t["isolated"]])
        else:
            rows = sorted(set(t["true"]), key=str)
            cols = sorted(set(t["isolated"]) | set(rows), key=str)
        counts = np.zeros((len(rows), len(cols)))
        hatch = np.zeros_like(counts, dtype=bool)
        for r in t.itertuples(index=False):
            i, j = rows.index(r.true), cols.index(r.isolated)
            counts[i, j] += r.count
            hatch[i, j] |= bool(r.non_isolable)
        share = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
        for i, j in zip(*np.nonzero(counts), strict=True):
            ax.text(j, i, f"{int(counts[i, j])}", ha="center", va="center", fontsize=8,
                    color="white" if share[i, j] > 0.6 else "black")  # fmt: skip
        for i, j in zip(*np.nonzero(hatch), strict=True):
            ax.add_patch(_hatched(j, i, "white" if share[i, j] > 0.6 else "0.3"))
        if axis == "joint":
            xs = ["not isolated" if c == NO_JOINT else str(c) for c in cols]
            ys = ["no single joint" if r == NO_JOINT else str(r) for r in rows]
        else:
            xs = ["not isolated" if c == "none" else str(c) for c in cols]
            ys = [str(r) for r in rows]
        ax.set_xticks(range(len(cols)), xs, rotation=30, ha="right")
        ax.set_yticks(range(len(rows)), ys)
        ax.set_xlabel(f"isolated {axis}")
        ax.set_ylabel(f"true {axis}")
        ax.set_title(f"isolation, {axis} × {axis} (runs)", fontsize=9)
    note = "hatched: pairs the residuals cannot tell apart (structurally non-isolable); "
    note += "shade: share of the true row"
    fig.text(0.5, 0.1 / fig.get_figheight(), note, ha="center", fontsize=8)
    return fig


def _hatched(x: float, y: float, colour: str) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, hatch="///", ec=colour, lw=0)


def _false_alarms(tables: dict[str, pd.DataFrame]) -> Figure | None:
    fa = tables["false_alarms"]
    if not len(fa):
        return None
    fa = fa[np.isclose(fa["factor"].astype(float), 1.0)]
    if not len(fa):
        return None
    fig, axes = _figure(1, 1, 5.2, 0.45 * len(fa) + 0.3, left=1.3, bottom=0.55, top=0.4)
    ax = axes[0, 0]
    y = np.arange(len(fa))
    rate = fa["rate_per_hour"].to_numpy(float)
    err = np.vstack([rate - fa["lower"].to_numpy(float), fa["upper"].to_numpy(float) - rate])
    err = np.clip(err, 0.0, None)
    ax.barh(y, rate, color="tab:red", alpha=0.6)
    ax.errorbar(rate, y, xerr=err, fmt="none", ecolor="k", capsize=3, lw=1)
    ax.set_yticks(
        y, [f"{d} ({n})" for d, n in zip(fa["detector"], fa["false_alarms"], strict=True)]
    )
    ax.set_xlabel("false alarms per hour (1/h), exact Poisson 95 % interval")
    ax.set_title(f"{fa['hours'].iloc[0]:.3g} h of fault-free runs, calibrated thresholds "
                 "(count in brackets)", fontsize=9)  # fmt: skip
    ax.grid(alpha=0.3, axis="x")
    return fig


_DRAW = {
    "detection": _detection,
    "delay_cdf": _delay_cdf,
    "roc": _roc,
    "mdf": _mdf,
    "confusion": _confusion,
    "false_alarms": _false_alarms,
}
