"""Beam geometry and material: the paper's steel cantilever."""
from __future__ import annotations

from dataclasses import dataclass

from . import _validate as v
from . import defaults as D

STIFFNESS_CHOICES = ("paper", "consistent")
_JOINT_FACTOR = {"paper": 3.0, "consistent": 1.0}


@dataclass(frozen=True)
class Beam:
    """A uniform rectangular cantilever, SI units.

    length_m: L [m]; width_m: b [m]; height_m: h [m] (bending is across h);
    youngs_modulus_pa: E [N/m²]; density_kg_m3: ρ [kg/m³]; gravity_m_s2: g [m/s²].
    Defaults are the paper's geometry (L = 0.5, b = 0.04, h = 0.005) with steel, which
    the paper omits but which reproduces its Tab. 1.
    """

    length_m: float = D.LENGTH_M
    width_m: float = D.WIDTH_M
    height_m: float = D.HEIGHT_M
    youngs_modulus_pa: float = D.YOUNGS_MODULUS_PA
    density_kg_m3: float = D.DENSITY_KG_M3
    gravity_m_s2: float = D.GRAVITY_M_S2

    def __post_init__(self):
        """Each field within `defaults.BEAM_RANGES` (physical; outside, the numbers break down)."""
        for name, (low, high) in D.BEAM_RANGES.items():
            object.__setattr__(self, name, v.real(name, getattr(self, name), low=low, high=high))

    @property
    def area_m2(self) -> float:
        """Cross-section area b·h [m²]."""
        return self.width_m * self.height_m

    @property
    def second_moment_m4(self) -> float:
        """Area moment of inertia I_x = b h³ / 12 [m⁴]."""
        return self.width_m * self.height_m ** 3 / 12.0

    @property
    def bending_stiffness_n_m2(self) -> float:
        """E I [N m²]."""
        return self.youngs_modulus_pa * self.second_moment_m4

    @property
    def mass_kg(self) -> float:
        """Total mass ρ b h L [kg]."""
        return self.density_kg_m3 * self.area_m2 * self.length_m

    def element_length_m(self, n: int) -> float:
        """ΔL = L / N [m]."""
        return self.length_m / v.integer("n", n, D.MIN_ELEMENTS, D.MAX_ELEMENTS)

    def element_mass_kg(self, n: int) -> float:
        """Δm = ρ b h ΔL [kg]."""
        return self.density_kg_m3 * self.area_m2 * self.element_length_m(n)

    def joint_stiffness_n_m_per_rad(self, n: int, stiffness: str = "paper") -> float:
        """K_δ [N m/rad]: 3EI/ΔL as eq. 1 ("paper") or EI/ΔL ("consistent")."""
        factor = _JOINT_FACTOR[v.choice("stiffness", stiffness, STIFFNESS_CHOICES)]
        return factor * self.bending_stiffness_n_m2 / self.element_length_m(n)
