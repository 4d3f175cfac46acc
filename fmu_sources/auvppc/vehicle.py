"""Vehicle parameters for the plant of eqs. (5)-(10).

Masses include added mass (diagonal model); damping is linear and negative.
Units: kg for m_u, m_v, m_w; kg m^2 for m_p, m_q, m_r; kg/s for X_u, Y_v,
Z_w; kg m^2/s for K_p, M_q, N_r.  The paper's own vehicle (its reference
[19]) is unknown, so neither set below is the paper's.
"""

from __future__ import annotations

from dataclasses import dataclass

from .checks import field_type_problems

MASS_NAMES = ("m_u", "m_v", "m_w", "m_p", "m_q", "m_r")
DAMPING_NAMES = ("X_u", "Y_v", "Z_w", "K_p", "M_q", "N_r")


@dataclass(frozen=True)
class VehicleParams:
    """Diagonal inertia (with added mass) and linear damping of the vehicle.

    Defaults: the 215-kg torpedo of the underactuated-tracking literature
    (Repoulias & Papadopoulos 2007); the roll pair m_p = 40 kg m^2,
    K_p = -50 kg m^2/s is our choice (docs/facts.md §3).
    """

    m_u: float = 215.0   # kg
    m_v: float = 265.0   # kg
    m_w: float = 265.0   # kg
    m_p: float = 40.0    # kg m^2, our choice
    m_q: float = 80.0    # kg m^2
    m_r: float = 80.0    # kg m^2
    X_u: float = -70.0   # kg/s
    Y_v: float = -100.0  # kg/s
    Z_w: float = -100.0  # kg/s
    K_p: float = -50.0   # kg m^2/s, our choice
    M_q: float = -50.0   # kg m^2/s
    N_r: float = -50.0   # kg m^2/s

    def problems(self) -> list[str]:
        """Return a list of human-readable problems; empty if admissible."""
        out = field_type_problems(self)
        bad = {p.split(" = ", 1)[0] for p in out}
        for name in MASS_NAMES:
            val = getattr(self, name)
            if name not in bad and not val > 0.0:
                out.append(f"{name} = {val!r} must be > 0 (a mass or inertia)")
        for name in DAMPING_NAMES:
            val = getattr(self, name)
            if name not in bad and not val < 0.0:
                out.append(f"{name} = {val!r} must be < 0 (linear damping is dissipative)")
        return out

    def as_tuple(self) -> tuple[float, ...]:
        """(m_u, m_v, m_w, m_p, m_q, m_r, X_u, Y_v, Z_w, K_p, M_q, N_r)."""
        return tuple(float(getattr(self, n)) for n in MASS_NAMES + DAMPING_NAMES)


#: The 215-kg torpedo (default).
TORPEDO_215 = VehicleParams()

#: REMUS 100: Prestero (2001), added mass included; damping linearized at
#: 1.5 m/s.  The source has no linear roll damping: K_p = -0.5 kg m^2/s is
#: our choice (a roll time constant m_p/|K_p| of about 0.5 s).
REMUS100 = VehicleParams(
    m_u=31.44, m_v=66.01, m_w=66.01, m_p=0.247, m_q=8.33, m_r=8.33,
    X_u=-2.43, Y_v=-42.9, Z_w=-42.9, K_p=-0.5, M_q=-3.0, N_r=-3.0,
)

VEHICLES = {"torpedo215": TORPEDO_215, "remus100": REMUS100}
