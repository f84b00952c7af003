"""Beam geometry and material: the paper's steel cantilever."""
from __future__ import annotations

from dataclasses import dataclass

from . import _validate as v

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

    length_m: float = 0.5
    width_m: float = 0.04
    height_m: float = 0.005
    youngs_modulus_pa: float = 210e9
    density_kg_m3: float = 7800.0
    gravity_m_s2: float = 9.81

    def __post_init__(self):
        for name, high in (("length_m", 100.0), ("width_m", 10.0), ("height_m", 10.0),
                           ("youngs_modulus_pa", 1e13), ("density_kg_m3", 1e5)):
            object.__setattr__(self, name, v.positive(name, getattr(self, name), high=high))
        object.__setattr__(self, "gravity_m_s2",
                           v.real("gravity_m_s2", self.gravity_m_s2, low=0.0, high=1e3))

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
        return self.length_m / v.integer("n", n, 1, 200)

    def element_mass_kg(self, n: int) -> float:
        """Δm = ρ b h ΔL [kg]."""
        return self.density_kg_m3 * self.area_m2 * self.element_length_m(n)

    def joint_stiffness_n_m_per_rad(self, n: int, stiffness: str = "paper") -> float:
        """K_δ [N m/rad]: 3EI/ΔL as eq. 1 ("paper") or EI/ΔL ("consistent")."""
        factor = _JOINT_FACTOR[v.choice("stiffness", stiffness, STIFFNESS_CHOICES)]
        return factor * self.bending_stiffness_n_m2 / self.element_length_m(n)
