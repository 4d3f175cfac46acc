"""The system of a run as a diagram: its components as boxes and its connections as arrows labelled
with the port's OSP-IS type and the members' units (from the OSP model descriptions beside the FMUs)
or, for scalar connections, the FMI type and unit of the variables; drawn as an SVG we generate."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

from .page import esc

log = logging.getLogger("cosim.report")

__all__ = ["Edge", "edges", "svg"]


@dataclass(frozen=True)
class Edge:
    """One connection of the system, as drawn.

    Attributes
    ----------
    src, dst
        Component names.
    text
        The connection as written (``"plant.pose -> controller.pose"``).
    kind
        The OSP-IS group type of a port connection (``"Generic"``, ``"LinearVelocity"``), or the FMI
        type of a scalar or wildcard connection (``"Real"``), or ``"?"`` if the FMUs could not be read.
    units
        The distinct units of the connected members, in order (``"N, N.m"``), or ``""``.
    members
        How many scalar connections it stands for (0 if unknown).
    """

    src: str
    dst: str
    text: str
    kind: str
    units: str
    members: int

    @property
    def label(self) -> str:
        """``"pose: Generic [1, m] (12)"``: what the arrow is labelled with."""
        var = self.text.split("->")[0].strip().split(".", 1)[-1]
        unit = f" [{self.units}]" if self.units else ""
        n = f" ({self.members})" if self.members > 1 else ""
        return f"{var}: {self.kind}{unit}{n}"


def _distinct(items: list[str]) -> str:
    seen: list[str] = []
    for u in items:
        if u and u not in seen:
            seen.append(u)
    return ", ".join(seen)


def edges(system: Any) -> list[Edge]:
    """The connections of ``system`` with their types and units; without readable FMUs, kind ``"?"``."""
    res = None
    try:
        from ..engine.system.resolve import resolve

        res = resolve(system)
    except Exception as exc:  # the diagram still shows the wiring as written
        log.info("report: the FMUs of %s could not be read for the diagram (%s)", system.name, exc)
    out = []
    for i, conn in enumerate(system.connections):
        text = str(conn)
        src, dst = conn.src_component, conn.dst_component
        if res is None:
            out.append(Edge(src, dst, text, "?", "", 0))
            continue
        members = [rc for rc in res.connections if rc.index == i]
        units = _distinct([getattr(rc.src_var, "unit", None) or "1" for rc in members if rc.src_var.type == "Real"])
        kind = _distinct([rc.src_var.type for rc in members]) or "?"
        omd = res.ports.get(src)
        group = omd.group(conn.src_variable) if omd is not None and not conn.is_wildcard else None
        if group is not None:
            kind = group.type
        out.append(Edge(src, dst, text, kind, units, len(members)))
    return out


def svg(components: list[tuple[str, str]], conns: list[Edge], width: int = 900, height: int = 460) -> str:
    """An SVG of the components (boxes on an ellipse, in declaration order) and the connections
    (curved arrows, each labelled by :attr:`Edge.label`; a pair of opposite arrows bends apart).

    Parameters
    ----------
    components
        ``(name, model)`` of each component.
    conns
        The connections (:func:`edges`).
    """
    bw, bh = 150, 46
    n = max(1, len(components))
    cx, cy, rx, ry = width / 2, height / 2, width / 2 - bw / 2 - 40, height / 2 - bh / 2 - 30
    pos = {}
    for k, (name, _model) in enumerate(components):
        a = -math.pi / 2 + 2 * math.pi * k / n if n > 1 else 0.0
        pos[name] = (cx + rx * math.cos(a), cy + ry * math.sin(a)) if n > 1 else (cx, cy)
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" id="system-diagram" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">',
             '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" markerHeight="7" '
             'orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#3b5b7a"/></marker></defs>']
    seen: dict[tuple[str, str], int] = {}
    for e in conns:
        if e.src not in pos or e.dst not in pos:
            continue
        k = seen[(e.src, e.dst)] = seen.get((e.src, e.dst), -1) + 1
        (x1, y1), (x2, y2) = pos[e.src], pos[e.dst]
        if e.src == e.dst:
            continue
        dx, dy = x2 - x1, y2 - y1
        d = math.hypot(dx, dy) or 1.0
        ux, uy = dx / d, dy / d
        # leave each box at its border, along the line between the centres
        def border(x: float, y: float, sx: float, sy: float) -> tuple[float, float]:
            tx = (bw / 2 + 4) / abs(sx) if sx else math.inf
            ty = (bh / 2 + 4) / abs(sy) if sy else math.inf
            s = min(tx, ty)
            return x + sx * s, y + sy * s
        ax_, ay_ = border(x1, y1, ux, uy)
        bx_, by_ = border(x2, y2, -ux, -uy)
        # bend to the left of the direction of travel, so that A->B and B->A part; a second A->B bends further
        bend = (0.15 + 0.2 * k) * d
        mx, my = (ax_ + bx_) / 2 - uy * bend, (ay_ + by_) / 2 + ux * bend
        lx, ly = (ax_ + 2 * mx + bx_) / 4, (ay_ + 2 * my + by_) / 4
        parts.append(f'<path class="edge" d="M{ax_:.1f},{ay_:.1f} Q{mx:.1f},{my:.1f} {bx_:.1f},{by_:.1f}" '
                     f'fill="none" stroke="#3b5b7a" stroke-width="1.4" marker-end="url(#arrow)">'
                     f'<title>{esc(e.text)}</title></path>')
        parts.append(f'<text class="edge-label" x="{lx:.1f}" y="{ly:.1f}" text-anchor="middle" fill="#17324d" '
                     f'paint-order="stroke" stroke="#fff" stroke-width="3">{esc(e.label)}</text>')
    for name, model in components:
        x, y = pos[name]
        parts.append(f'<g class="component"><rect x="{x - bw / 2:.1f}" y="{y - bh / 2:.1f}" width="{bw}" '
                     f'height="{bh}" rx="6" fill="#e8f0f8" stroke="#17324d"/>'
                     f'<text x="{x:.1f}" y="{y - 4:.1f}" text-anchor="middle" font-weight="bold" '
                     f'font-size="13">{esc(name)}</text><text x="{x:.1f}" y="{y + 13:.1f}" '
                     f'text-anchor="middle" fill="#555">{esc(model)}</text></g>')
    parts.append("</svg>")
    return "".join(parts)
