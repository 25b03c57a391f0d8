"""The sub-grid viscosity's mixing length near solids (numerics.sgs.mixing_length): the distance
raster it reads, and mu_t against the Smagorinsky viscosity of the same velocity field."""
from pathlib import Path

import numpy as np
import pytest
import taichi as ti

from conftest import continuity_walk_at_dt_zero, cubic_spline_grad_2d

ROOT = Path(__file__).resolve().parents[1]


def test_wall_distance_raster_gives_the_height_above_the_treads_and_zero_inside_the_steps():
    from sph_taichi.config import load_scene
    from sph_taichi.params import derive
    from sph_taichi.scene.build import solids_of, wall_distance_raster

    scene = load_scene(ROOT / "configs" / "stepped_channel_d080.yaml", ["numerics.dx=0.0125"])
    params = derive(scene)
    solids = solids_of(scene, params)
    pts = np.array([[0.0875, -0.05], [0.10, 0.0]])  # on the first tread below the riser's top, on the top step
    r = wall_distance_raster(solids, pts, 0.1, 0.005)
    assert r.values.ndim == 2 and r.values.min() == 0.0
    # nodes above the middle of the first tread (y = -0.05 from x = 0 to 0.175): the height above it,
    # while the riser at x = 0 and the next step's edge are farther away
    ix = round((0.0875 - r.origin[0]) / r.spacing)
    for y in (-0.04, -0.03, -0.02):
        iy = round((y - r.origin[1]) / r.spacing)
        node = np.array(r.origin) + r.spacing * np.array([ix, iy])
        assert abs(node[1] - y) < 1e-9
        assert r.values[ix, iy] == pytest.approx(y + 0.05, abs=1e-9)
    # inside the solid below the tread: clipped at 0
    iy = round((-0.07 - r.origin[1]) / r.spacing)
    assert r.values[ix, iy] == 0.0


def _shear_mu_t(sets):
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / "poiseuille.yaml",
                       ["numerics.sgs.enabled=true", "numerics.precision=f64"] + sets)
    sim = Simulation(scene)
    s = sim.solver
    st = s.state
    n = st.n_active
    x = st.x.to_numpy()[:n]
    kind = st.kind.to_numpy()[:n]
    v = np.zeros_like(x)
    fluid = kind == 0
    L = 1.0e-3
    v[fluid, 0] = 1e-3 * np.sin(np.pi * x[fluid, 1] / L)  # a shear that vanishes only at the centre line
    st.v.from_numpy(np.concatenate([v, np.zeros((st.v.shape[0] - n, 2))]))
    continuity_walk_at_dt_zero(s)
    return s, x, fluid, st.mu_t.to_numpy()[:n]


def test_mixing_length_scales_the_smagorinsky_viscosity_by_the_distance_to_the_plates(ti64_exact):
    """Same particles, same velocity field: mu_t with the mixing length is the Smagorinsky mu_t times
    max(Cs dx, min(kappa d, cap))^2 / (Cs dx)^2, d the distance to the nearer plate."""
    cap = 1.0e-4  # kappa d reaches it at d = 0.24 mm, inside the 1 mm channel
    s0, x, fluid, mu0 = _shear_mu_t([])
    s1, x1, fluid1, mu1 = _shear_mu_t([f"numerics.sgs.mixing_length={cap}"])
    assert not s0.mixing and s1.mixing
    np.testing.assert_array_equal(x, x1)
    P = s1.params
    d = np.minimum(x[:, 1], 1.0e-3 - x[:, 1])
    cs_dx = P.sgs_cs * P.dx
    want = np.maximum(cs_dx, np.minimum(P.sgs_kappa * d, cap)) ** 2 / cs_dx**2
    sel = fluid & (mu0 > 1e-3 * mu0[fluid].max())  # away from the centre line, where |S| -> 0
    assert sel.sum() > 50
    np.testing.assert_allclose(mu1[sel] / mu0[sel], want[sel], rtol=1e-9)
    # both regimes are present: kappa d near the plates and the cap in the middle (the Smagorinsky floor
    # is not reached: the first particles lie dx / 2 off the plates, kappa dx / 2 = 0.2 dx > Cs dx)
    capped = np.isclose(want, (cap / cs_dx) ** 2, rtol=1e-12)
    assert (capped & sel).sum() > 20
    assert (sel & ~capped & (want > 1.0)).sum() > 20


def _lattice_mu_t(walk, velocity):
    """mu_t of the continuity walk (dt = 0: the midpoints are the positions) for a 12 x 12 block of water
    at rest density in a tank without gravity, moving with ``velocity`` (a function of the positions)."""
    from sph_taichi.config import scene_from_dict
    from sph_taichi.simulation import Simulation

    scene = scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": [0.0, 0.0],
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
        "fluids": [{"phase": "water", "min": [0.02, 0.02], "size": [0.12, 0.12]}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     "sgs": {"enabled": True, "cs": 0.15}},
        "runtime": {"pair_walk": walk},
    })
    sim = Simulation(scene)
    s = sim.solver
    st = s.state
    n = st.n_active
    x = st.x.to_numpy()[:n]
    fluid = st.kind.to_numpy()[:n] == 0
    v = np.zeros_like(x)
    v[fluid] = velocity(x[fluid])
    st.v.from_numpy(np.concatenate([v, np.zeros((st.v.shape[0] - n, 2))]))
    continuity_walk_at_dt_zero(s)
    return s.params, x, fluid, v, st.rho.to_numpy()[:n], st.mu_t.to_numpy()[:n]


@pytest.mark.parametrize("walk", ["gather", "once"])
@pytest.mark.parametrize("flow", ["shear", "strain"])
def test_smagorinsky_viscosity_of_a_uniform_velocity_gradient(ti64_exact, walk, flow):
    """physics.md section 3: mu_t = rho (Cs dx)^2 |S|, |S| = sqrt(2 S:S). For u = (G y, 0), S:S = G^2/2 and
    |S| = |G|; for u = (E x, -E y), S:S = 2 E^2 and |S| = 2 |E|. At the interior particles of a lattice (a
    full support of fluid) the SPH gradient sum_b V_b (v_b - v_a) (x) grad_a W_ab of a linear field is the
    exact gradient times the lattice moment M = sum_b V_b (y_b - y_a) d W/d y_a (1.0105 for the cubic spline
    at h = 1.3 dx, not 1: the sum is not the integral), so mu_t = rho (Cs dx)^2 M |S| there. Also against the
    brute-force numpy sum over each interior particle's neighbours."""
    G, E = -3.0, 2.0
    if flow == "shear":
        velocity = lambda x: np.stack([G * x[:, 1], np.zeros(len(x))], axis=1)  # noqa: E731
        S_norm = abs(G)
    else:
        velocity = lambda x: np.stack([E * x[:, 0], -E * x[:, 1]], axis=1)  # noqa: E731
        S_norm = 2.0 * abs(E)
    P, x, fluid, v, rho, mu_t = _lattice_mu_t(walk, velocity)
    h, dx = P.h, P.dx
    assert P.kernel == "cubic_spline" and P.sgs_cs == 0.15
    np.testing.assert_allclose(rho[fluid], 1000.0, rtol=1e-12)
    # interior: every lattice node within 2h is a fluid particle (the full disc of nodes, counted on a grid)
    k = np.arange(-3, 4)
    nodes = dx * np.stack(np.meshgrid(k, k), axis=-1).reshape(-1, 2)
    full = int(np.sum((np.sum(nodes**2, axis=1) < (2 * h) ** 2) & np.any(nodes != 0, axis=1)))
    xf = x[fluid]
    V = P.phases[0].mass / rho[fluid]
    want_bf, interior = [], []
    for a in range(len(xf)):
        r = xf[a] - xf
        r2 = np.sum(r * r, axis=1)
        nb = (r2 < (2 * h) ** 2) & (r2 > 0.0)
        d_other = np.linalg.norm(x[~fluid] - xf[a], axis=1).min()
        interior.append(nb.sum() == full and d_other >= 2 * h)
        gv = np.einsum("b,bi,bj->ij", V[nb], v[fluid][nb] - v[fluid][a], cubic_spline_grad_2d(r[nb], h))
        S = 0.5 * (gv + gv.T)
        want_bf.append(rho[fluid][a] * (P.sgs_cs * dx) ** 2 * np.sqrt(2.0 * np.sum(S * S)))
    interior = np.array(interior)
    assert interior.sum() >= 30
    got = mu_t[fluid][interior]
    np.testing.assert_allclose(got, np.array(want_bf)[interior], rtol=1e-9)
    # the analytic value with the lattice moment (the same at every interior particle)
    r = -nodes[np.any(nodes != 0, axis=1)]
    M = np.sum(dx**2 * -r[:, 1] * cubic_spline_grad_2d(r, h)[:, 1])
    assert abs(M - 1.0) < 0.02
    np.testing.assert_allclose(got, 1000.0 * (0.15 * dx) ** 2 * M * S_norm, rtol=1e-9)


def test_mixing_length_follows_the_stepped_channel_into_its_periodic_stage(ti64):
    """The solver of each stage gets the distance raster (the periodic stage's solver is made from the
    particles of the main region): at the fluid particles it gives the distance to the chute's profile."""
    from sph_taichi.config import load_scene
    from sph_taichi.scene.build import solids_of, surface_distance
    from sph_taichi.simulation import Simulation

    scene = load_scene(ROOT / "configs" / "stepped_channel_d080.yaml", [
        "numerics.dx=0.0125", "numerics.t_end=0.01", "output.interval=0.01", "render=null",
        "numerics.sgs.enabled=true", "numerics.sgs.mixing_length=0.0045",
        "boundaries.stages=[{t: 0.0, mode: open}, {t: 0.005, mode: periodic}]"])
    sim = Simulation(scene)
    assert sim.solver.mixing
    summary = sim.run(progress=False)
    s = sim.solver
    assert summary["status"] == "ok" and s.cells.shifted and s.mixing  # the periodic stage's solver
    st = s.state
    n = st.n_active
    fluid = st.kind.to_numpy()[:n] == 0
    x = st.x.to_numpy()[:n][fluid]
    out = ti.field(ti.f64, shape=len(x))
    xs = ti.Vector.field(2, ti.f64, shape=len(x))
    xs.from_numpy(x)

    @ti.kernel
    def lookup():
        for i in range(out.shape[0]):
            out[i] = s._wall_distance(xs[i])

    lookup()
    want = np.maximum(surface_distance(solids_of(scene, s.params), x), 0.0)
    assert len(x) > 100 and want.max() > 0.05
    # bilinear: exact where the distance is linear over a cell (above a tread or beside a riser), and
    # within sqrt(2) / 2 node spacings where the nearest feature changes (corners)
    err = np.abs(out.to_numpy() - want)
    spacing = s.wall_dist_raster.spacing
    assert spacing == 0.5 * s.params.dx
    assert (err < 1e-6 * spacing).mean() > 0.5
    assert err.max() <= 0.5 * np.sqrt(2.0) * spacing
    mu_t = st.mu_t.to_numpy()[:n][fluid]
    assert np.isfinite(mu_t).all() and (mu_t > 0).mean() > 0.9
