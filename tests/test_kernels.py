"""Smoothing kernels: normalisation, lattice sums, gradients, and the viscosity coefficient."""
import math

import numpy as np
import pytest
import taichi as ti

from sph_taichi.physics.kernels import (CubicSpline, WendlandC2, radial_moment_integral,
                                        viscosity_coefficient)

KERNELS = [CubicSpline, WendlandC2]


def taichi_kernel_values(kernel, q: np.ndarray):
    """f(q) and f'(q) evaluated by the Taichi functions the solver uses."""
    n = len(q)
    qf = ti.field(ti.f64, n)
    f = ti.field(ti.f64, n)
    df = ti.field(ti.f64, n)
    qf.from_numpy(q)

    @ti.kernel
    def run():
        for i in range(n):
            f[i] = kernel.f(qf[i])
            df[i] = kernel.df(qf[i])

    run()
    return f.to_numpy(), df.to_numpy()


@pytest.mark.parametrize("kernel", KERNELS)
def test_taichi_functions_match_numpy_twins(ti64, kernel):
    q = np.linspace(0.0, 2.5, 251)
    f, df = taichi_kernel_values(kernel, q)
    np.testing.assert_allclose(f, kernel.f_np(q), atol=1e-14)
    np.testing.assert_allclose(df, kernel.df_np(q), atol=1e-14)
    assert np.all(f[q >= 2.0] == 0.0) and np.all(df[q >= 2.0] == 0.0)


def test_cubic_spline_is_the_papers_shape():
    """Eq. 12: f = [(2-q)^3 - 4(1-q)^3]/6 (q <= 1), (2-q)^3/6 (1 <= q <= 2): 2/3 of the
    textbook 1 - 1.5 q^2 + 0.75 q^3, continuous with a continuous derivative at q = 1."""
    q = np.linspace(0, 1, 11)
    np.testing.assert_allclose(CubicSpline.f_np(q), (2 / 3) * (1 - 1.5 * q**2 + 0.75 * q**3), atol=1e-14)
    eps = 1e-7
    assert abs(CubicSpline.f_np(1 - eps) - CubicSpline.f_np(1 + eps)) < 1e-6
    assert abs(CubicSpline.df_np(1 - eps) - CubicSpline.df_np(1 + eps)) < 1e-6
    # derivative against a finite difference
    q = np.linspace(0.05, 1.95, 39)
    fd = (CubicSpline.f_np(q + 1e-6) - CubicSpline.f_np(q - 1e-6)) / 2e-6
    np.testing.assert_allclose(CubicSpline.df_np(q), fd, atol=1e-7)


@pytest.mark.parametrize("kernel,dims", [(CubicSpline, (1, 2, 3)), (WendlandC2, (2, 3))])
def test_integral_is_one(kernel, dims):
    for d in dims:
        assert radial_moment_integral(kernel, d, kernel.f_np) == pytest.approx(1.0, abs=1e-10)


def lattice_sums(kernel, dim, hdx, offset):
    """sum_b W(x - x_b) V and sum_b gradW V at a point x = offset * dx from a lattice node."""
    h = 1.0
    dx = h / hdx
    n = int(math.ceil(2 * hdx)) + 2
    axes = [np.arange(-n, n + 1) * dx] * dim
    pts = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    r_vec = np.asarray(offset) * dx - pts
    r = np.linalg.norm(r_vec, axis=1)
    alpha = kernel.alpha(dim) / h**dim
    V = dx**dim
    w_sum = np.sum(alpha * kernel.f_np(r / h)) * V
    with np.errstate(invalid="ignore", divide="ignore"):
        coef = np.where(r > 0, alpha * kernel.df_np(r / h) / (h * r), 0.0)
    g_sum = (coef[:, None] * r_vec).sum(axis=0) * V
    return w_sum, g_sum


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("dim", [2, 3])
def test_lattice_sums_in_the_interior(kernel, dim):
    """Partition of unity on a square lattice, at nodes and at random points between them:
    the cubic spline is within 0.5 % of 1 for h/dx = 1.3 and 1.5, Wendland C2 within 1.5 %
    and 0.6 % (it needs more neighbours), both within 0.15 % at h/dx = 2. The gradient sum
    is zero by symmetry at a node and equals the derivative of the W sum elsewhere."""
    tols = {"cubic_spline": {1.3: 0.005, 1.5: 0.005, 2.0: 0.0015},
            "wendland_c2": {1.3: 0.015, 1.5: 0.006, 2.0: 0.0015}}[kernel.name]
    rng = np.random.default_rng(3)
    for hdx, tol in tols.items():
        w, g = lattice_sums(kernel, dim, hdx, [0.0] * dim)
        assert w == pytest.approx(1.0, abs=tol)
        assert np.abs(g).max() < 1e-12
        for _ in range(5):
            assert lattice_sums(kernel, dim, hdx, rng.uniform(-0.5, 0.5, dim))[0] == pytest.approx(1.0, abs=tol)
    hdx = 1.3
    dx = 1.0 / hdx
    for _ in range(5):
        off = rng.uniform(-0.5, 0.5, dim)
        w, g = lattice_sums(kernel, dim, hdx, off)
        # grad of sum W V by central differences (in units of 1/h)
        fd = np.zeros(dim)
        for a in range(dim):
            e = np.zeros(dim)
            e[a] = 1e-4
            fd[a] = (lattice_sums(kernel, dim, hdx, off + e)[0] - lattice_sums(kernel, dim, hdx, off - e)[0]) \
                / (2e-4 * dx)
        np.testing.assert_allclose(g, fd, atol=1e-6)
        assert np.abs(g).max() < 0.05  # ~0 compared with |gradW| ~ 1/h


def test_viscosity_coefficient_derivation():
    """C_mu of Eq. 9 tends, for eta -> 0, to 4 d (d + 2) / ((d + 1) <q>) with <q> = int q W dV
    (the closed form in the docstring); with eta = 0.1 it is slightly larger."""
    for kernel, d in ((CubicSpline, 2), (CubicSpline, 3), (WendlandC2, 2), (WendlandC2, 3)):
        mean_q = radial_moment_integral(kernel, d, lambda q: q * kernel.f_np(q))
        closed = 4 * d * (d + 2) / ((d + 1) * mean_q)
        assert viscosity_coefficient(kernel, d, eta=0.0) == pytest.approx(closed, rel=1e-6)
        assert viscosity_coefficient(kernel, d, eta=0.1) > closed
    assert viscosity_coefficient(CubicSpline, 2, 0.1) == pytest.approx(15.007, abs=1e-3)


def test_viscous_operator_on_a_lattice():
    """Eq. 9 with the derived C_mu applied to u = y^2 e_x on a lattice gives nu * laplacian(u)
    = 2 nu: to 0.1 % at h/dx = 1.5; at 1.3 the lattice sum is 3.3 % low (the discretisation
    error that the Poiseuille test sees), at 1.2 (configs/dam_break.yaml) 9.7 % low."""
    c_mu = viscosity_coefficient(CubicSpline, 2)

    def ratio(hdx):
        h = 1.0
        dx = h / hdx
        n = int(3 * hdx) + 2
        g = np.arange(-n, n + 1) * dx
        X, Y = (m.ravel() for m in np.meshgrid(g, g, indexing="ij"))
        r = np.hypot(X, Y)
        keep = (r > 0) & (r < 2 * h)
        X, Y, r = X[keep], Y[keep], r[keep]
        s = np.sqrt(r * r + 0.01 * h * h)
        Wp = CubicSpline.alpha(2) * CubicSpline.df_np(r / h) / h**3
        # particle a at the origin: v_ab . r_ab = x_b y_b^2, gradW_x = W' (-x_b)/r, mu_ab = mu/2
        ax = -(c_mu / (2 * h)) * np.sum(dx * dx * X * X * Y * Y * Wp / (r * s))
        return ax / 2.0

    assert ratio(1.5) == pytest.approx(1.0, abs=1e-3)
    assert ratio(1.3) == pytest.approx(0.967, abs=2e-3)
    assert ratio(1.2) == pytest.approx(0.903, abs=2e-3)
