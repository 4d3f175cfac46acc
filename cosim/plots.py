"""Figures in the manner of the paper's Figs. 3 and 4.

``trajectory_figure``: 3-D desired vs actual path with the current as arrows
(Fig. 3).  ``errors_figure``: e_d, e_o, e_t with their funnels, and a zoom on
the steady state (Fig. 4).  Both take the recorded structured array.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from auvppc.control import PpcParams


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def trajectory_figure(data: np.ndarray, path: Path, title: str = "", plant: str = "plant",
                      reference: str = "reference", disturbance: str = "disturbance",
                      overlays: Sequence[tuple[str, np.ndarray]] = ()) -> Path:
    """3-D desired (red, solid) vs actual (blue, dashed) path and current arrows."""
    plt = _plt()
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(data[f"{reference}.ref.x"], data[f"{reference}.ref.y"], data[f"{reference}.ref.z"],
            "r-", lw=1.5, label="desired $p_d(t)$")
    ax.plot(data[f"{plant}.pose.x"], data[f"{plant}.pose.y"], data[f"{plant}.pose.z"],
            "b--", lw=1.2, label="AUV $p(t)$")
    for label, arr in overlays:
        ax.plot(arr["x"], arr["y"], arr["z"], ":", lw=1, label=label)
    ax.scatter([data[f"{plant}.pose.x"][0]], [data[f"{plant}.pose.y"][0]], [data[f"{plant}.pose.z"][0]],
               color="b", s=20)
    cx = f"{disturbance}.current.x"
    if cx in data.dtype.names:
        idx = np.linspace(0, len(data) - 1, 12).astype(int)
        px, py, pz = (data[f"{plant}.pose.{c}"][idx] for c in "xyz")
        cu, cv, cw = (data[f"{disturbance}.current.{c}"][idx] for c in "xyz")
        ax.quiver(px, py, pz, cu, cv, cw, length=4.0, color="g", label="ocean current")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(title or "Trajectory tracking in 3-D space")
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def errors_figure(data: np.ndarray, path: Path, controller_params: Mapping[str, Any] | None = None,
                  steady_from: float | None = None, controller: str = "controller", title: str = "",
                  overlays: Sequence[tuple[str, np.ndarray]] = ()) -> Path:
    """e_d, e_o, e_t (black) with their performance bounds (grey, dashed);
    right column: zoom on the steady state.  ``overlays`` are extra
    ``(label, array with time/e_d/e_o/e_t)`` curves, e.g. a reference."""
    plt = _plt()
    cp = {k: v for k, v in dict(controller_params or {}).items() if k != "strict"}
    P = PpcParams(**cp)
    t = data["time"]
    c = controller + "."
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), gridspec_kw={"width_ratios": [2, 1]})
    rows = (("e_d", "d", "$e_d$ [m]"), ("e_o", "o", "$e_o$ [-]"), ("e_t", "t", "$e_t$ [-]"))
    if steady_from is None or steady_from >= t[-1]:
        steady_from = t[0] + 0.75 * (t[-1] - t[0])
    zoom = t >= steady_from
    for r, (name, ch, ylabel) in enumerate(rows):
        e = data[f"{c}err.{name}"]
        rho = P.funnel(ch)
        rho_t = (rho.rho_0 - rho.rho_inf) * np.exp(-rho.l * (t - t[0])) + rho.rho_inf
        lo = np.full_like(t, P.rho_low) if ch == "d" else -rho_t
        for col, m in ((0, slice(None)), (1, zoom)):
            ax = axes[r, col]
            ax.plot(t[m], rho_t[m], color="0.5", ls="--", lw=1)
            ax.plot(t[m], lo[m], color="0.5", ls="--", lw=1)
            ax.plot(t[m], e[m], "k-", lw=1, label="co-simulation")
            for label, arr in overlays:
                tm = arr["time"]
                mm = slice(None) if col == 0 else tm >= steady_from
                ax.plot(tm[mm], arr[name][mm], ":", lw=1.2, label=label)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(ylabel)
        axes[r, 1].set_title("steady state" if r == 0 else "", fontsize=9)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(title or "Tracking errors and prescribed performance bounds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
