"""Figures of rovtune (matplotlib, Agg backend only; nothing opens a window).

* the paper's figures 2-5 for ``rovtune reproduce`` (solid: fuzzy P+ID, dotted: PID);
* box plots per current-speed bin and trajectories over their paths (``evaluate``);
* optimiser convergence (``tune``) and the policy comparison (``compare``).

Axes are in the NED horizontal plane: east ``y`` to the right, north ``x`` up.
"""

from __future__ import annotations

import math
import os
from typing import Sequence

import matplotlib

matplotlib.use("Agg", force=True)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_STYLE = {"fuzzy": dict(color="C0", linestyle="-", linewidth=1.6, label="hybrid fuzzy P+ID"),
          "pid": dict(color="C3", linestyle=":", linewidth=1.8, label="PID")}


def _save(fig, path) -> None:
    fig.tight_layout()
    tmp = f"{path}.tmp.png"
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)  # a failed write (full disk) leaves no temporary file
        raise
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- paper figures


def paper_figures(traces: dict, path_xy: np.ndarray | None, outdir) -> list[str]:
    """Figures 2-5 of the paper from ``{"fuzzy": trace, "pid": trace}``
    (:func:`rovtune.trace_episode` dicts); ``path_xy`` the desired path ``(n, 2)``
    (``x``, ``y``). Returns the file names written."""
    outdir = os.fspath(outdir)
    names = []
    order = [k for k in ("pid", "fuzzy") if k in traces]  # fuzzy drawn last, on top

    fig, ax = plt.subplots(figsize=(6, 6))
    if path_xy is not None:
        ax.plot(path_xy[:, 1], path_xy[:, 0], color="0.6", linewidth=3, alpha=0.6, label="desired path")
    for k in order:
        tr = traces[k]
        ax.plot(tr["y"], tr["x"], **_STYLE[k])
    ax.plot([traces[order[0]]["y"][0]], [traces[order[0]]["x"][0]], "ko", markersize=4, label="start")
    ax.set_xlabel("y, east (m)")
    ax.set_ylabel("x, north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title("Fig. 2: path-following trajectory")
    names.append("fig2_trajectory.png")
    _save(fig, os.path.join(outdir, names[-1]))

    fig, axs = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    for k in order:
        tr = traces[k]
        axs[0].plot(tr["t"], tr["l_t"], **_STYLE[k])
        axs[1].plot(tr["t"], tr["l_n"], **_STYLE[k])
    axs[0].set_ylabel("along-track error $l_t$ (m)")
    axs[1].set_ylabel("cross-track error $l_n$ (m)")
    axs[1].set_xlabel("time (s)")
    for a in axs:
        a.grid(True, alpha=0.3)
        a.axhline(0, color="0.5", linewidth=0.8)
    axs[0].legend(loc="best")
    axs[0].set_title("Fig. 3: path-following position error")
    names.append("fig3_position_error.png")
    _save(fig, os.path.join(outdir, names[-1]))

    fig, ax = plt.subplots(figsize=(7, 4))
    ref = traces[order[-1]]
    ax.plot(ref["t"], np.degrees(np.unwrap(ref["psi_sf"])), color="0.6", linewidth=3, alpha=0.6,
            label=r"path tangent $\psi_{SF}$")
    for k in order:
        tr = traces[k]
        ax.plot(tr["t"], np.degrees(np.unwrap(tr["psi"])), **_STYLE[k])
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"heading angle $\psi$ (deg, unwrapped)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title("Fig. 4: heading angle")
    names.append("fig4_heading.png")
    _save(fig, os.path.join(outdir, names[-1]))

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ref["t"], ref["u_cmd"], color="0.6", linewidth=3, alpha=0.6, label=r"commanded $u_{cmd}$")
    for k in order:
        tr = traces[k]
        ax.plot(tr["t"], tr["V_t"], **_STYLE[k])
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"resultant velocity $V_t$ (m/s)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title("Fig. 5: resultant velocity")
    names.append("fig5_velocity.png")
    _save(fig, os.path.join(outdir, names[-1]))
    return names


# --------------------------------------------------------------------------- evaluation


def box_by_bin(groups: dict[str, Sequence[np.ndarray]], bin_labels: Sequence[str], path, *,
               xlabel: str, ylabel: str, title: str = "") -> None:
    """Box plots of one metric per bin, side by side for every entry of ``groups``
    (``{label: [values of bin 0, values of bin 1, ...]}``)."""
    nb = len(bin_labels)
    labels = list(groups)
    k = len(labels)
    width = 0.8 / k
    fig, ax = plt.subplots(figsize=(max(6, 1.0 + nb * (0.6 + 0.45 * k)), 4.5))
    handles = []
    for i, lab in enumerate(labels):
        data = [np.asarray(g, dtype=float)[np.isfinite(np.asarray(g, dtype=float))] for g in groups[lab]]
        pos = np.arange(nb) + (i - (k - 1) / 2) * width
        keep = [j for j in range(nb) if len(data[j])]
        if not keep:
            continue
        bp = ax.boxplot([data[j] for j in keep], positions=pos[keep], widths=width * 0.85,
                        patch_artist=True, showfliers=True, flierprops=dict(markersize=2, alpha=0.5))
        for patch in bp["boxes"]:
            patch.set_facecolor(f"C{i % 10}")
            patch.set_alpha(0.55)
        handles.append(plt.Rectangle((0, 0), 1, 1, color=f"C{i % 10}", alpha=0.55))
    ax.set_xticks(np.arange(nb))
    counts = [max((len(groups[lab][j]) for lab in labels), default=0) for j in range(nb)]
    ax.set_xticklabels([f"{b}\nn={c}" for b, c in zip(bin_labels, counts)])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_yscale("log")
    ax.grid(True, axis="y", alpha=0.3)
    if k > 1:
        ax.legend(handles, labels, loc="upper left", fontsize=8, ncol=min(k, 4))
    if title:
        ax.set_title(title)
    _save(fig, path)


def trajectories(trajs: Sequence[dict], path, *, title: str = "") -> None:
    """A few trajectories over their paths, one panel each."""
    k = len(trajs)
    if k == 0:
        return
    cols = min(k, 2)
    rows = math.ceil(k / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(5 * cols, 4.6 * rows), squeeze=False)
    for a, tr in zip(axs.ravel(), trajs):
        p = tr["path"]
        a.plot(p[:, 1], p[:, 0], color="0.6", linewidth=3, alpha=0.6, label="path")
        a.plot(tr["y"], tr["x"], color="C0", linewidth=1.3, label="vehicle")
        a.plot([tr["y"][0]], [tr["x"][0]], "ko", markersize=4)
        _zoom(a, np.asarray(tr["y"]), np.asarray(tr["x"]))
        a.set_xlabel("y, east (m)")
        a.set_ylabel("x, north (m)")
        a.set_title(f"episode {tr['episode']}: IAE {tr['iae']:.1f} m s", fontsize=9)
        a.grid(True, alpha=0.3)
    for a in axs.ravel()[k:]:
        a.axis("off")
    axs[0, 0].legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    _save(fig, path)


def _zoom(ax, h, v, pad: float = 8.0) -> None:
    """Equal-aspect view of the trajectory (not of the whole, possibly long, path)."""
    ok = np.isfinite(h) & np.isfinite(v)
    if not ok.any():
        return
    h, v = h[ok], v[ok]
    span = max(np.ptp(h), np.ptp(v)) * 1.1 + 2 * pad
    ch, cv = (h.min() + h.max()) / 2, (v.min() + v.max()) / 2
    ax.set_xlim(ch - span / 2, ch + span / 2)
    ax.set_ylim(cv - span / 2, cv + span / 2)
    ax.set_aspect("equal", adjustable="box")


def convergence(curves: dict[str, tuple[np.ndarray, np.ndarray]], path, *, reference: float | None = None,
                ylabel: str = "objective", title: str = "") -> None:
    """Best-so-far objective against simulations used, one curve per optimiser."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, (lab, (x, y)) in enumerate(curves.items()):
        ax.plot(x, np.minimum.accumulate(y), color=f"C{i}", linewidth=1.8, label=f"{lab} (best so far)")
        ax.plot(x, y, ".", color=f"C{i}", markersize=3, alpha=0.35)
    if reference is not None and math.isfinite(reference):
        ax.axhline(reference, color="k", linestyle="--", linewidth=1, label="paper settings")
    ax.set_xlabel("episode simulations used")
    ax.set_ylabel(ylabel)
    ys = [np.asarray(y, float) for _, y in curves.values()]
    ys = np.concatenate(ys + ([np.array([reference], float)] if reference is not None else []))
    ys = ys[np.isfinite(ys)]
    if len(ys):
        lo, hi = float(np.min(ys)), float(np.quantile(ys, 0.9))
        ax.set_ylim(lo - 0.05 * (hi - lo + 1e-9), hi + 0.1 * (hi - lo + 1e-9))
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    _save(fig, path)


def compare_bars(labels: Sequence[str], pct: Sequence[float], lo: Sequence[float], hi: Sequence[float],
                 path, *, title: str = "", xlabel: str = "mean cross-track IAE vs paper (%)") -> None:
    """Horizontal bars of the paired % change against the reference, with 95 % CIs."""
    fig, ax = plt.subplots(figsize=(7, 0.6 * len(labels) + 1.5))
    y = np.arange(len(labels))[::-1]
    pct = np.asarray(pct, float)
    err = np.array([np.asarray(pct) - np.asarray(lo, float), np.asarray(hi, float) - pct])
    err = np.where(np.isfinite(err), err, 0)
    colors = ["C2" if v < 0 else "C3" for v in np.nan_to_num(pct)]
    ax.barh(y, np.nan_to_num(pct), xerr=err, color=colors, alpha=0.7, capsize=3)
    ax.axvline(0, color="k", linewidth=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels(labels)
    ax.set_xlabel(xlabel)
    ax.grid(True, axis="x", alpha=0.3)
    if title:
        ax.set_title(title)
    _save(fig, path)


# --------------------------------------------------------------------------- certificate maps

#: Verdict codes of ``rovtune certify`` and their colours (green: certified; greys and reds:
#: why not).
VERDICT_COLOURS = {"C": "#2ca02c", "S": "#bcbd22", "U": "#7f7f7f", "R": "#d62728", "E": "#ff7f0e", "N": "#1f1f1f"}


def certificate_maps(maps: Sequence[dict], path, *, codes: dict[str, str]) -> None:
    """One panel per policy: the verdict code of every (speed, radius) point of
    ``rovtune certify`` (``maps``: ``{"label", "speeds", "radii", "cells"}``, ``cells`` rows
    over radii of codes over speeds); ``codes`` maps a code to its meaning (the legend)."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    order = list(VERDICT_COLOURS)
    cmap = ListedColormap([VERDICT_COLOURS[c] for c in order])
    width = 2.6 + len(maps) * (1.4 + 0.45 * len(maps[0]["speeds"]))
    fig, axes = plt.subplots(1, len(maps), figsize=(width, 1.8 + 0.4 * len(maps[0]["radii"])), squeeze=False)
    for ax, m in zip(axes[0], maps):
        grid = np.array([[order.index(c) for c in row] for row in m["cells"]], dtype=float)
        ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=len(order) - 0.5, aspect="auto")
        for i, row in enumerate(m["cells"]):
            for j, c in enumerate(row):
                ax.text(j, i, c, ha="center", va="center", color="white", fontsize=9)
        ax.set_xticks(range(len(m["speeds"])))
        ax.set_xticklabels([f"{u:g}" for u in m["speeds"]])
        ax.set_yticks(range(len(m["radii"])))
        ax.set_yticklabels(["line" if r is None else f"R {r:g} m" for r in m["radii"]])
        ax.set_xlabel("commanded speed (m/s)")
        ax.set_title(m["label"], fontsize=10)
    used = sorted({c for m in maps for row in m["cells"] for c in row}, key=order.index)
    axes[0][-1].legend(handles=[Patch(color=VERDICT_COLOURS[c], label=f"{c}: {codes[c]}") for c in used],
                       loc="upper left", bbox_to_anchor=(1.03, 1.0), fontsize=8, frameon=False)
    _save(fig, path)


def certified_shares(rows: Sequence[dict], path, *, title: str = "") -> None:
    """Per policy, the share of sampled decisions with loop-certified gains and with the
    engine's heading-loop flag, with 95 % intervals (``rovtune certify --suite``; ``rows``:
    :func:`rovtune.certify.sample_decisions` answers with a ``label``)."""
    fig, ax = plt.subplots(figsize=(9.0, 0.7 * len(rows) + 1.6))
    y = np.arange(len(rows))[::-1]
    for k, (key, colour, name) in enumerate([("loop_certified", "C2", "whole-loop certificate"),
                                             ("heading_certified", "C7", "engine flag (heading loop)")]):
        v = np.array([100 * r[key] for r in rows])
        lo = np.array([100 * r[f"{key}_ci95"][0] for r in rows])
        hi = np.array([100 * r[f"{key}_ci95"][1] for r in rows])
        ax.barh(y + (0.2 if k == 0 else -0.2), v, height=0.38, xerr=[v - lo, hi - v], color=colour, alpha=0.8,
                capsize=3, label=name)
    ax.set_yticks(y)
    ax.set_yticklabels([r.get("label", r["policy"]) for r in rows])
    ax.set_xlim(0, 102)
    ax.set_xlabel("sampled decisions with certified gains (%)")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    _save(fig, path)
