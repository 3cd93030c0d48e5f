"""A lumped-mass pantograph file."""

from __future__ import annotations

from dataclasses import dataclass

from .schema import _fail, param


@dataclass(frozen=True, kw_only=True)
class PantographConfig:
    """Lumped mass-spring-damper pantograph of 1-3 levels, head first (seed Eq. 1-3)."""

    name: str = param("", "description", "")
    masses_kg: tuple[float, ...] = param("kg", "masses, head first", lo=0.0, lo_open=True)
    stiffnesses_N_m: tuple[float, ...] = param(
        "N/m", "spring below each mass (the last one connects to the roof)", lo=0.0)
    dampings_N_s_m: tuple[float, ...] = param(
        "N s/m", "damper below each mass; the last is the roof damper moving up", lo=0.0)
    roof_damping_down_N_s_m: float | None = param(
        "N s/m", "one-way roof damper while the lowest mass moves down (default: same as up)",
        None, lo=0.0, physics="left out: the roof damper is symmetric")
    static_force_N: float = param("N", "static uplift P0 on the lowest mass (EN 50367 sets the "
                                  "mean contact force aimed at: 0.00097 v^2 + 70 N on AC lines, "
                                  "v in km/h, printed as the run's 'target'; with the aerodynamic "
                                  "force, this is what brings a run's mean near it)", lo=0.0)
    aero_level: int | None = param("", "level carrying the aerodynamic force (0 = head); "
                                   "default 1 (upper frame), or 0 for one level", None, lo=0)
    aero_coefficients: tuple[float, ...] = param(
        "N, N h/km, N h^2/km^2", "aerodynamic force c0 + c1 v + c2 v^2, v in km/h",
        factory=lambda: (0.0, 0.0, 0.0), physics="(0, 0, 0): no aerodynamic uplift")
    provenance: dict | None = param("", "free-form source notes", None)

    def check(self, ctx: str, path: str) -> None:
        n = len(self.masses_kg)
        if not 1 <= n <= 3:
            raise _fail(ctx, f"{path}.masses_kg" if path else "masses_kg", list(self.masses_kg),
                        "1, 2 or 3 masses", "kg")
        for key in ("stiffnesses_N_m", "dampings_N_s_m"):
            if len(getattr(self, key)) != n:
                raise _fail(ctx, f"{path}.{key}" if path else key, list(getattr(self, key)),
                            f"{n} values, one per mass")
        if self.aero_level is not None and self.aero_level >= n:
            raise _fail(ctx, "aero_level", self.aero_level, f"a level index below {n}")
        if len(self.aero_coefficients) != 3:
            raise _fail(ctx, "aero_coefficients", list(self.aero_coefficients), "three values")

    @property
    def levels(self) -> int:
        return len(self.masses_kg)

    def aero_force(self, speed_km_h: float) -> float:
        """Aerodynamic uplift at the given speed (N)."""
        c0, c1, c2 = self.aero_coefficients
        return c0 + c1 * speed_km_h + c2 * speed_km_h**2
