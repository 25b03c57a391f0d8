"""The density diffusion (numerics.density_diffusion, terms.density_diffusion): the delta-SPH term of
Molteni and Colagrossi (2009) with the hydrostatic density difference removed (Fourtakas et al. 2019),

    D_a = delta h c0 sum_b 2 ((rho_a - rho_b) - (rho_a - rho_b)_H) (r_ab . grad_a W_ab)/(r^2 + 0.01 h^2) V_b,

(rho_a - rho_b)_H = rho0 g . r_ab / c0^2, over the fluid neighbours b of the same phase (no walls). With every
velocity zero the continuity walk's density rate is this term alone (Eq. 6 adds m_b v_ab . grad W = 0)."""
import numpy as np
import pytest

from sph_taichi.config import scene_from_dict
from sph_taichi.simulation import Simulation

from conftest import continuity_walk_at_dt_zero, cubic_spline_grad_2d

DELTA = 0.1


def block(walk: str, gravity, size=(0.12, 0.12)):
    """A block of water (dx = 1 cm, 12 x 12 particles) in a tank, at rest."""
    return scene_from_dict({
        "dim": 2, "domain": {"min": [0, 0], "max": [0.16, 0.16]}, "gravity": list(gravity),
        "phases": [{"name": "water", "rho0": 1000.0, "mu": 1e-3}],
        "solids": [{"type": "tank", "min": [0, 0], "size": [0.16, 0.16]}],
        "fluids": [{"phase": "water", "min": [0.02, 0.0], "size": list(size)}],
        "numerics": {"dx": 0.01, "t_end": 1.0, "u_ref": 1.0, "precision": "f64", "artificial_viscosity": 0.0,
                     "density_diffusion": DELTA},
        "runtime": {"pair_walk": walk},
    })


def density_rate(scene, rho_of=None):
    """(params, x, kind, rho, drho) of the continuity walk at rest (dt = 0: the midpoints are the positions),
    the fluid densities set to ``rho_of(x)`` first where given (the builder's otherwise)."""
    sim = Simulation(scene)
    s = sim.solver
    st = s.state
    n = st.n_active
    x = st.x.to_numpy()[:n]
    kind = st.kind.to_numpy()[:n]
    fluid = kind == 0
    assert np.all(st.v.to_numpy()[:n] == 0.0)
    if rho_of is not None:
        rho = st.rho.to_numpy()
        rho[:n][fluid] = rho_of(x[fluid])
        st.rho.from_numpy(rho)
    continuity_walk_at_dt_zero(s)
    return s.params, x, kind, st.rho.to_numpy()[:n], st.drho.to_numpy()[:n]


def brute_force(P, x, kind, rho, hydrostatic=True):
    """D_a of the module docstring for every fluid particle, summed in numpy over its fluid neighbours."""
    h = P.h
    fluid = np.flatnonzero(kind == 0)
    rho0 = P.phases[0].rho0
    g = np.asarray(P.gravity, float)
    out = np.zeros(len(fluid))
    for n, a in enumerate(fluid):
        r = x[a] - x[fluid]
        r2 = np.sum(r * r, axis=1)
        nb = (r2 < (2 * h) ** 2) & (r2 > 0.0)
        b = fluid[nb]
        r, r2 = r[nb], r2[nb]
        diff = rho[a] - rho[b]
        if hydrostatic:
            diff = diff - rho0 * (r @ g) / P.c0**2
        V_b = P.phases[0].mass / rho[b]
        rg = np.sum(r * cubic_spline_grad_2d(r, h), axis=1)
        out[n] = DELTA * h * P.c0 * np.sum(2.0 * diff * rg / (r2 + 0.01 * h * h) * V_b)
    return out


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_density_diffusion_vanishes_on_a_hydrostatic_column(ti64_exact, walk):
    """A water column 12 cm deep on the floor, under gravity, at the hydrostatic density of the term's
    hydrostatic part, rho = rho0 (1 + |g| (H - y) / c0^2): each pair's density difference is its hydrostatic
    one, so the term is zero at every particle to round-off, also at the free surface and next to the walls
    (where the support is cut off and the term without its hydrostatic part is largest)."""
    g = 9.81
    H = 0.12
    rho0 = 1000.0

    def c0_of(scene):
        from sph_taichi.params import derive

        return derive(scene).c0

    scene = block(walk, (0.0, -g))
    c0 = c0_of(scene)
    P, x, kind, rho, drho = density_rate(scene, lambda xf: rho0 * (1.0 + g * (H - xf[:, 1]) / c0**2))
    assert P.c0 == c0 and P.gravity[1] == -g
    fluid = kind == 0
    raw = brute_force(P, x, kind, rho, hydrostatic=False)  # Molteni and Colagrossi's term alone
    scale = np.abs(raw).max()
    assert scale > 0.0
    # the plain term is not zero here: the stratification would diffuse without the hydrostatic part
    top = x[fluid][:, 1] > H - P.dx
    assert np.all(raw[top] > 0.5 * scale)
    np.testing.assert_allclose(drho[fluid], 0.0, atol=1e-10 * scale)


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_density_diffusion_of_the_built_hydrostatic_column_is_the_documented_sum(ti64_exact, walk):
    """The builder's column (Tait density of the weight above each particle, not linear in depth): the
    rate at every fluid particle is the brute-force sum of the documented term, and small beside the term
    without its hydrostatic part."""
    P, x, kind, rho, drho = density_rate(block(walk, (0.0, -9.81)))
    fluid = kind == 0
    assert np.ptp(rho[fluid]) > 0.0
    want = brute_force(P, x, kind, rho)
    raw = brute_force(P, x, kind, rho, hydrostatic=False)
    np.testing.assert_allclose(drho[fluid], want, rtol=1e-9, atol=1e-12 * np.abs(raw).max())
    assert np.abs(want).max() < 0.1 * np.abs(raw).max()


@pytest.mark.parametrize("walk", ["gather", "once"])
def test_density_diffusion_damps_a_sinusoidal_perturbation_and_conserves_mass(ti64_exact, walk):
    """Without gravity, rho = rho0 (1 + eps sin(k x) cos(k y)) on the block's lattice: the rate is the
    brute-force sum of the documented term at every particle, its volume-weighted sum sum_a V_a D_a is zero
    (pairwise antisymmetric flux: what a gains times V_a, b loses times V_b; the total mass-weighted change
    of the continuity sum), and in the interior (a full support of fluid) it has the opposite sign of the
    perturbation (a discrete delta h c0 laplacian)."""
    rho0, eps = 1000.0, 1e-3
    k = 2.0 * np.pi / 0.06  # six particle spacings per wavelength, two wavelengths across the block

    def perturbation(xf):
        return np.sin(k * (xf[:, 0] - 0.02)) * np.cos(k * xf[:, 1])

    P, x, kind, rho, drho = density_rate(block(walk, (0.0, 0.0)), lambda xf: rho0 * (1.0 + eps * perturbation(xf)))
    fluid = kind == 0
    xf = x[fluid]
    D = drho[fluid]
    V = P.phases[0].mass / rho[fluid]
    assert np.abs(V * D).max() > 0.0
    assert abs(np.sum(V * D)) < 1e-12 * np.sum(np.abs(V * D))
    # interior: at least 2h from the block's edges and the walls
    lo, hi = np.array([0.02, 0.0]), np.array([0.14, 0.12])
    interior = np.all((xf - lo > 2 * P.h) & (hi - xf > 2 * P.h), axis=1)
    s = perturbation(xf)
    sel = interior & (np.abs(s) > 0.2)
    assert sel.sum() >= 10
    assert np.all(D[sel] * s[sel] < 0.0)
    want = brute_force(P, x, kind, rho)
    np.testing.assert_allclose(D, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())
