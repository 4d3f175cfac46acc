"""Figures in the manner of the paper's Figs. 3 and 4, and of the actuator loop.

``trajectory_figure``: 3-D desired vs actual path with the current as arrows
(Fig. 3).  ``errors_figure``: e_d, e_o, e_t with their funnels, and a zoom on
the steady state (Fig. 4).  ``actuator_figure``: demanded against achieved
wrench and the actuator commands against their limits (a WrenchAllocator in
the loop).  ``funnels_figure``: all six normalized errors against |xi| < 1.
``outputs_figure``: each component's recorded outputs, for any system.
All take the recorded structured array.  For comparisons of controllers
(:mod:`cosim.compare`): ``comparison_errors_figure`` overlays several
controllers' e_d, e_o, e_t on PPC's funnels, ``comparison_effort_figure``
their wrench and its running integral of |tau|; both take arrays per run.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from auvppc.control import PpcParams

from .metrics import funnel_rho

#: The rows of the error figures: column, funnel channel, axis label.
_ERROR_ROWS = (("e_d", "d", "$e_d$ [m]"), ("e_o", "o", "$e_o$ [-]"), ("e_t", "t", "$e_t$ [-]"))


#: zlib level of the PNGs: the same pixels as the default 6, about 10 % larger files, a third less
#: time in the encoder (for the paper's two figures, 0.14 -> 0.09 s).
PNG_COMPRESS_LEVEL = 1


def save(fig, path, dpi: int = 110) -> None:
    """``fig.savefig`` to a temporary file beside ``path``, renamed into place
    (:func:`cosim.engine.io.atomic_path`): a reader never sees half a figure.
    A PNG is compressed at :data:`PNG_COMPRESS_LEVEL`."""
    from ..engine.io import atomic_path

    png = Path(path).suffix.lower() == ".png"
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, **({"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if png else {}))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _finish(fig, path: Path, title: str | None, axes: np.ndarray | None = None) -> Path:
    """Label the time axis of ``axes``' bottom row, give ``fig`` its ``title`` (none: no
    suptitle), lay it out, save it to ``path`` and close it."""
    if axes is not None:
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    save(fig, path, dpi=110)
    _plt().close(fig)
    return Path(path)


def _bounds(params: PpcParams, ch: str, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The upper and lower bound of channel ``ch``'s funnel at ``t`` [s] since its start:
    rho(t) and rho_low for e_d, +-rho(t) for e_o and e_t."""
    rho = funnel_rho(t, params)[ch]
    return rho, (np.full_like(t, params.rho_low) if ch == "d" else -rho)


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
    return _finish(fig, path, None)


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
    if steady_from is None or steady_from >= t[-1]:
        steady_from = t[0] + 0.75 * (t[-1] - t[0])
    zoom = t >= steady_from
    for r, (name, ch, ylabel) in enumerate(_ERROR_ROWS):
        e = data[f"{c}err.{name}"]
        rho_t, lo = _bounds(P, ch, t - t[0])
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
    return _finish(fig, path, title or "Tracking errors and prescribed performance bounds", axes)


def _names(data: np.ndarray) -> set[str]:
    return set(data.dtype.names or ())


def _shade(ax, t: np.ndarray, mask: np.ndarray, color: str, label: str | None = None) -> None:
    """Shade the intervals of ``t`` where ``mask`` is true."""
    if not mask.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    first = True
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color=color, alpha=0.25, lw=0,
                   label=label if first else None)
        first = False


def actuator_figure(data: np.ndarray, path: Path, limits: Mapping[str, float] | None = None,
                    controller: str = "controller", allocator: str = "allocator", plant: str = "plant",
                    title: str = "") -> Path:
    """Demanded against achieved wrench, and actuator commands against their limits.

    Left column, per axis X [N], M [N.m], N [N.m]: the controller's demand
    ``tau.*``, the allocator's expected wrench ``alloc.*`` (the forward model
    at the saturated commands) and, if recorded, the plant's actuator wrench
    ``act.*`` (after the lags).  Right column: the allocator's commands
    ``cmd.n`` [rpm], ``cmd.delta_r``, ``cmd.delta_s`` [deg], the plant's
    actuator states ``act.*`` and the limits (dashed).  Intervals where the
    allocator flags saturation (``sat.*``) are shaded in both columns.

    Parameters
    ----------
    data : structured array
        The recording (``time`` plus ``component.variable`` columns).
    path : Path
        The PNG to write.
    limits : mapping, optional
        ``n_max`` [rpm], ``delta_max_r``, ``delta_max_s`` [rad]; default
        Fossen's REMUS 100 (1525 rpm, 15 deg).
    """
    import math

    plt = _plt()
    lim = {"n_max": 1525.0, "delta_max_r": math.radians(15.0), "delta_max_s": math.radians(15.0)}
    lim.update(dict(limits or {}))
    names = _names(data)
    t = data["time"]
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    rows = (("X", "n", "$X$ [N]", "propeller $n$ [rpm]", 1.0, lim["n_max"]),
            ("M", "delta_s", "$M$ [N m]", r"stern planes $\delta_s$ [deg]", 180.0 / math.pi, lim["delta_max_s"]),
            ("N", "delta_r", "$N$ [N m]", r"rudder $\delta_r$ [deg]", 180.0 / math.pi, lim["delta_max_r"]))
    for r, (w, a, wlabel, alabel, scale, amax) in enumerate(rows):
        sat = data[f"{allocator}.sat.{a}"].astype(bool) if f"{allocator}.sat.{a}" in names else np.zeros(len(t), bool)
        ax = axes[r, 0]
        if f"{controller}.tau.{w}" in names:
            ax.plot(t, data[f"{controller}.tau.{w}"], color="0.6", lw=1, label="demanded (controller)")
        if f"{allocator}.alloc.{w}" in names:
            ax.plot(t, data[f"{allocator}.alloc.{w}"], "b-", lw=1, label="expected (allocator)")
        if f"{plant}.act.{w}" in names:
            ax.plot(t, data[f"{plant}.act.{w}"], "k--", lw=0.9, label="achieved (plant)")
        _shade(ax, t, sat, "r", "saturated")
        ax.set_ylabel(wlabel)
        ax.grid(alpha=0.3)
        ax = axes[r, 1]
        if f"{allocator}.cmd.{a}" in names:
            ax.plot(t, data[f"{allocator}.cmd.{a}"] * scale, "b-", lw=1, label="command")
        if f"{plant}.act.{a}" in names:
            ax.plot(t, data[f"{plant}.act.{a}"] * scale, "k--", lw=0.9, label="state (after the lag)")
        for s in (1.0, -1.0):
            ax.axhline(s * amax * scale, color="r", ls=":", lw=1, label="limit" if s > 0 else None)
        _shade(ax, t, sat, "r")
        ax.set_ylabel(alabel)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 1].legend(loc="upper right", fontsize=8)
    return _finish(fig, path, title or "Wrench allocation: demanded vs achieved, commands vs limits", axes)


def funnels_figure(data: np.ndarray, path: Path, controller: str = "controller", title: str = "") -> Path:
    """The six normalized errors xi_d .. xi_r against the funnel |xi| < 1.

    Uses the controller's recorded ``xi.*`` (before saturation); a channel
    that leaves its funnel shows |xi| >= 1, and its first exit is marked.
    """
    plt = _plt()
    names = _names(data)
    t = data["time"]
    labels = {"d": "distance $\\xi_d$", "o": "heading $\\xi_o$", "t": "pitch angle $\\xi_t$",
              "u": "surge $\\xi_u$", "q": "pitch rate $\\xi_q$", "r": "yaw rate $\\xi_r$"}
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True)
    for i, ch in enumerate("dotuqr"):
        ax = axes[i % 3, i // 3]
        col = f"{controller}.xi.{ch}"
        if col in names:
            xi = data[col]
            ax.plot(t, np.clip(xi, -1.5, 1.5), "k-", lw=0.9)
            out = np.flatnonzero(np.abs(xi) >= 1.0)
            if len(out):
                ax.axvline(t[out[0]], color="r", lw=1)
                ax.text(t[out[0]], 1.2, f" exit at {t[out[0]]:.1f} s", color="r", fontsize=8)
            ax.set_title(f"{labels[ch]}: peak {np.max(np.abs(xi)):.3f}", fontsize=9)
        for s in (1.0, -1.0):
            ax.axhline(s, color="0.5", ls="--", lw=1)
        ax.set_ylim(-1.5, 1.5)
        ax.grid(alpha=0.3)
    return _finish(fig, path, title or "Normalized errors against their funnels (|xi| < 1)", axes)


def comparison_errors_figure(runs: Sequence[tuple[str, np.ndarray, Mapping[str, np.ndarray]]], path: Path,
                             params: PpcParams, steady_from: float | None = None, title: str = "") -> Path:
    """e_d, e_o, e_t of several controllers overlaid on the same (PPC's) funnels.

    Parameters
    ----------
    runs : sequence of (label, t, errors)
        ``t`` [s], shape (n,); ``errors`` with ``e_d`` [m], ``e_o``, ``e_t``
        [1] of shape (n,) (e.g. :func:`cosim.analysis.metrics.tracking_errors`).
    path : Path
        The PNG to write.
    params : PpcParams
        The funnels: rho_d(t) and rho_low for e_d, +-rho_o(t), +-rho_t(t).
    steady_from : float, optional
        Start of the zoom of the right column [s]; default the last quarter.
    """
    plt = _plt()
    t_all = np.concatenate([r[1] for r in runs])
    t0, t1 = float(t_all.min()), float(t_all.max())
    if steady_from is None or steady_from >= t1:
        steady_from = t0 + 0.75 * (t1 - t0)
    tg = np.linspace(t0, t1, 2000)
    fig, axes = plt.subplots(3, 2, figsize=(12, 8.5), gridspec_kw={"width_ratios": [2, 1]})
    for r, (name, ch, ylabel) in enumerate(_ERROR_ROWS):
        rho, lo = _bounds(params, ch, tg)
        for col in (0, 1):
            ax = axes[r, col]
            gm = slice(None) if col == 0 else tg >= steady_from
            ax.fill_between(tg[gm], lo[gm], rho[gm], color="0.85", lw=0,
                            label="PPC funnel" if (r, col) == (0, 0) else None)
            ax.plot(tg[gm], rho[gm], color="0.45", ls="--", lw=0.9)
            ax.plot(tg[gm], lo[gm], color="0.45", ls="--", lw=0.9)
            zoom_vals = []
            for label, t, err in runs:
                m = slice(None) if col == 0 else t >= steady_from
                ax.plot(t[m], err[name][m], lw=1.0, label=label)
                if col == 1 and np.any(m):
                    zoom_vals.append(err[name][m])
            if col == 1 and zoom_vals:  # the zoom shows the errors and the band they should be in
                v = np.concatenate(zoom_vals + [rho[gm], lo[gm]])
                v = v[np.isfinite(v)]
                if len(v):
                    pad = 0.1 * (v.max() - v.min() or 1.0)
                    ax.set_ylim(v.min() - pad, v.max() + pad)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(ylabel)
                if ch == "d":
                    ax.set_yscale("symlog", linthresh=0.1)
        axes[r, 1].set_title("steady state" if r == 0 else "", fontsize=9)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    return _finish(fig, path, title or "Tracking errors of each controller over PPC's funnels", axes)


def comparison_effort_figure(runs: Sequence[tuple[str, np.ndarray, Mapping[str, np.ndarray]]], path: Path,
                             title: str = "") -> Path:
    """The wrench of several controllers (left) and its running integral of |tau| dt (right).

    Parameters
    ----------
    runs : sequence of (label, t, wrench)
        ``t`` [s], shape (n,); ``wrench`` with ``X`` [N], ``M``, ``N`` [N m] of shape (n,).
    path : Path
        The PNG to write.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 2, figsize=(12, 8), sharex=True)
    units = {"X": "$X$ [N]", "M": "$M$ [N m]", "N": "$N$ [N m]"}
    iunits = {"X": r"$\int |X| dt$ [N s]", "M": r"$\int |M| dt$ [N m s]", "N": r"$\int |N| dt$ [N m s]"}
    for r, w in enumerate(("X", "M", "N")):
        for label, t, tau in runs:
            if w not in tau:
                continue
            y = np.asarray(tau[w], dtype=float)
            axes[r, 0].plot(t, y, lw=0.8, label=label)
            cum = np.concatenate(([0.0], np.cumsum(0.5 * (np.abs(y[1:]) + np.abs(y[:-1])) * np.diff(t))))
            axes[r, 1].plot(t, cum, lw=1.0, label=label)
        axes[r, 0].set_ylabel(units[w])
        axes[r, 1].set_ylabel(iunits[w])
        for c in (0, 1):
            axes[r, c].grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    return _finish(fig, path, title or "Control effort", axes)


#: Curves drawn in one panel of :func:`outputs_figure` before the rest are left out (and said so).
OUTPUTS_PER_PANEL = 12


def outputs_figure(data: np.ndarray, path: Path, outputs: Mapping[str, Sequence[str]], title: str = "") -> Path:
    """Each component's recorded outputs against time, one panel per component.

    The figure of a run of anyone's system (no roles of this project).  A panel holds at most
    :data:`OUTPUTS_PER_PANEL` curves; its title says how many more were recorded.  Booleans are
    drawn as 0 and 1.

    Parameters
    ----------
    data
        The recorded structured array (``time`` and ``component.variable`` columns).
    outputs
        ``{component: [column, ...]}``: the columns to draw, panels in this order; components
        without columns get no panel.
    """
    plt = _plt()
    panels = [(c, list(cols)) for c, cols in outputs.items() if cols]
    if not panels:
        raise ValueError("no recorded output to draw")
    t = data["time"]
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.4 * len(panels) + 0.8), sharex=True, squeeze=False)
    for ax, (comp, cols) in zip(axes[:, 0], panels):
        for col in cols[:OUTPUTS_PER_PANEL]:
            ax.plot(t, data[col].astype(np.float64), lw=1, label=col.split(".", 1)[1])
        more = len(cols) - OUTPUTS_PER_PANEL
        ax.set_title(comp + (f" ({more} more outputs recorded, not drawn)" if more > 0 else ""), fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=2 if len(cols) > 6 else 1)
    return _finish(fig, path, title or "Recorded outputs", axes)
