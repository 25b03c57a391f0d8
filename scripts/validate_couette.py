"""Start-up plane Couette flow (configs/couette.yaml: the upper plate slides, its particles stay put)
against the series solution at several resolutions across the channel, and at the config's resolution
with h/dx = 1.3. Writes docs/images/couette_*.png and the couette section of docs/validation.md.

    python scripts/validate_couette.py                       # L/dx = 20, 40, 80 and 40 at h/dx = 1.3
    python scripts/validate_couette.py --quick               # L/dx = 20 only
    python scripts/validate_couette.py --resolutions 20 40 --alt-h-over-dx 1.2

The runs, tables and figures are those of scripts/validate_poiseuille.py, for this flow.
"""
from __future__ import annotations

import validate_poiseuille as P
from sph_taichi.analysis import couette_series


def _couette_scene(probe, L, nu):
    sliding = [s for s in probe.solids if s.velocity is not None and any(s.velocity)]
    if len(sliding) != 1:
        raise SystemExit(f"configs/couette.yaml: expected one sliding plate, found {len(sliding)}")
    V0 = sliding[0].velocity[0]
    return (V0, f"(the plate at y = 0 at rest, the one at y = L = {L:g} m sliding along x at V0 = {V0:g} m/s from "
                f"t = 0, its particles staying put (`solids.1.velocity`); nu = {nu:g} m^2/s, no body force, periodic "
                f"along x, no artificial viscosity)", "divided by V0")


COUETTE = dict(
    name="couette", config="couette.yaml", table="couette_series_solution_nondim.csv",
    title="Start-up Couette flow (Morris, Fox and Zhu 1997)", series=couette_series, scene=_couette_scene,
    length_keys=("domain.max.0", "solids.0.size.0", "solids.1.size.0", "fluids.0.size.0"), ylabel="v / V0",
    fast_reading=None, doc=__doc__,
    alt_reading="The steady Couette profile, V0 y / L, does not depend on nu: a viscous term weaker than "
                "mu laplacian(v) (the lattice-sum shortfall at h/dx below 1.5 that the config's comment states) "
                "slows only the start.")


if __name__ == "__main__":
    P.main(flow=COUETTE)
