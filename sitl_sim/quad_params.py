"""Vehicle parameters of the paper's Table I, with units beside every value.

Table I prints decimal commas (``5,15.10^-3`` = 5.15e-3); the values below are read as
points. Its unit for b (kg m) is wrong: b maps ω² (rad²/s²) to newtons, so it is N s².
The rotor-speed limit is not in the paper; the default gives a thrust-to-weight ratio of
2 (ERRATA.md, Table I), ω_max = √(2 m g / 4b) ≈ 1376 rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

DEFAULT_THRUST_TO_WEIGHT = 2.0


@dataclass(frozen=True, kw_only=True)
class QuadParams:
    """Quadrotor model constants (paper Table I, eq. 33 and 35).

    Attributes:
        mass_kg: m, 1 kg.
        arm_length_m: l, rotor arm, 0.3 m.
        ixx_kgm2, iyy_kgm2, izz_kgm2: body inertia about x, y, z, kg m².
        rotor_inertia_kgm2: J, rotor inertia, kg m² (the gyroscopic term of eq. 33).
        thrust_factor_ns2: b, rotor thrust = b ω², N s².
        drag_factor: d of eq. (35), U4 = d b (−ω1² + ω2² − ω3² + ω4²); Table I gives 1.
        gravity_mps2: g, 9.81 m/s².
        omega_max_radps: rotor speed limit; None gives thrust-to-weight 2.
    """

    mass_kg: float = 1.0
    arm_length_m: float = 0.3
    ixx_kgm2: float = 5.15e-3
    iyy_kgm2: float = 5.15e-3
    izz_kgm2: float = 9.31e-3
    rotor_inertia_kgm2: float = 3.26e-5
    thrust_factor_ns2: float = 2.59e-6
    drag_factor: float = 1.0
    gravity_mps2: float = 9.81
    omega_max_radps: float | None = field(default=None)

    def __post_init__(self) -> None:
        for name in ("mass_kg", "arm_length_m", "ixx_kgm2", "iyy_kgm2", "izz_kgm2",
                     "rotor_inertia_kgm2", "thrust_factor_ns2", "drag_factor", "gravity_mps2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"QuadParams.{name} must be a positive finite number, got {value!r}")
        if self.omega_max_radps is None:
            object.__setattr__(self, "omega_max_radps", math.sqrt(
                DEFAULT_THRUST_TO_WEIGHT * self.mass_kg * self.gravity_mps2 / (4 * self.thrust_factor_ns2)))
        elif not (math.isfinite(self.omega_max_radps) and self.omega_max_radps > self.hover_rotor_speed_radps):
            raise ValueError(
                f"QuadParams.omega_max_radps must exceed the hover rotor speed "
                f"{self.hover_rotor_speed_radps:.1f} rad/s, got {self.omega_max_radps!r}")

    @property
    def hover_rotor_speed_radps(self) -> float:
        """ω_h = √(m g / 4b), each rotor at hover (973 rad/s for Table I)."""
        return math.sqrt(self.mass_kg * self.gravity_mps2 / (4 * self.thrust_factor_ns2))

    @property
    def max_thrust_n(self) -> float:
        """Total thrust with every rotor at ω_max."""
        assert self.omega_max_radps is not None
        return 4 * self.thrust_factor_ns2 * self.omega_max_radps ** 2

    # The constants of eq. (41)-(43) as the errata reads them (Bouabdallah [10]).
    @property
    def a1(self) -> float:
        return (self.iyy_kgm2 - self.izz_kgm2) / self.ixx_kgm2

    @property
    def a2(self) -> float:
        return self.rotor_inertia_kgm2 / self.ixx_kgm2

    @property
    def a3(self) -> float:
        return (self.izz_kgm2 - self.ixx_kgm2) / self.iyy_kgm2

    @property
    def a4(self) -> float:
        return self.rotor_inertia_kgm2 / self.iyy_kgm2

    @property
    def a5(self) -> float:
        return (self.ixx_kgm2 - self.iyy_kgm2) / self.izz_kgm2

    @property
    def b1(self) -> float:
        return self.arm_length_m / self.ixx_kgm2

    @property
    def b2(self) -> float:
        return self.arm_length_m / self.iyy_kgm2

    @property
    def b3(self) -> float:
        return 1.0 / self.izz_kgm2


DEFAULT_QUAD = QuadParams()
