"""Smoothing kernels W(r, h) with support 2h, as Taichi functions and numpy twins.

The paper's kernel (Eq. 12) is the cubic B-spline written as f(q) = [(2-q)^3 - 4(1-q)^3]/6
for q <= 1 and (2-q)^3/6 for 1 <= q <= 2 (q = r/h). That shape is 2/3 of the textbook
1 - 1.5 q^2 + 0.75 q^3, so W = alpha_d f(q) with alpha_d = 1/h (1D), 15/(7 pi h^2) (2D),
3/(2 pi h^3) (3D) integrates to one. Wendland C2, (1 - q/2)^4 (2q + 1), is the option with
alpha_d = 7/(4 pi h^2) (2D), 21/(16 pi h^3) (3D).

Each kernel is a small class whose ``f`` and ``df`` are ti.func of q; the normalisation
alpha_d / h^d is a run-time number held in the solver's parameter field, so changing h does
not recompile anything.
"""

import math

import numpy as np
import taichi as ti


class CubicSpline:
    name = "cubic_spline"

    @staticmethod
    def alpha(dim: int) -> float:
        """Normalisation for h = 1 (Eq. 12 shape)."""
        return {1: 1.0, 2: 15.0 / (7.0 * math.pi), 3: 3.0 / (2.0 * math.pi)}[dim]

    # Without branches: (1 - q)_+ and (2 - q)_+ give the same numbers bit for bit as the
    # piecewise form (the missing terms are exact zeros), and whether q < 1 is random for a
    # disordered particle cloud, which a branch would mispredict about every other pair.
    @staticmethod
    @ti.func
    def f(q):
        a = ti.max(2.0 - q, 0.0)
        b = ti.max(1.0 - q, 0.0)
        return (a * a * a - 4.0 * b * b * b) / 6.0

    @staticmethod
    @ti.func
    def df(q):
        a = ti.max(2.0 - q, 0.0)
        b = ti.max(1.0 - q, 0.0)
        return 0.5 * (4.0 * b * b - a * a)

    @staticmethod
    def f_np(q):
        q = np.asarray(q, dtype=np.float64)
        a = np.clip(2.0 - q, 0.0, None)
        b = np.clip(1.0 - q, 0.0, None)
        return (a**3 - 4.0 * b**3) / 6.0

    @staticmethod
    def df_np(q):
        q = np.asarray(q, dtype=np.float64)
        a = np.clip(2.0 - q, 0.0, None)
        b = np.clip(1.0 - q, 0.0, None)
        return 0.5 * (4.0 * b**2 - a**2)


class WendlandC2:
    name = "wendland_c2"

    @staticmethod
    def alpha(dim: int) -> float:
        if dim == 1:
            raise ValueError("the Wendland C2 form used here is defined for 2D and 3D")
        return {2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}[dim]

    @staticmethod
    @ti.func
    def f(q):
        out = 0.0
        if q < 2.0:
            a = 1.0 - 0.5 * q
            a2 = a * a
            out = a2 * a2 * (2.0 * q + 1.0)
        return out

    @staticmethod
    @ti.func
    def df(q):
        out = 0.0
        if q < 2.0:
            a = 1.0 - 0.5 * q
            out = -5.0 * q * a * a * a
        return out

    @staticmethod
    def f_np(q):
        q = np.asarray(q, dtype=np.float64)
        a = np.clip(1.0 - 0.5 * q, 0.0, None)
        return a**4 * (2.0 * q + 1.0)

    @staticmethod
    def df_np(q):
        q = np.asarray(q, dtype=np.float64)
        a = np.clip(1.0 - 0.5 * q, 0.0, None)
        return -5.0 * q * a**3


KERNELS = {"cubic_spline": CubicSpline, "wendland_c2": WendlandC2}


def get_kernel(name: str):
    return KERNELS[name]


def unit_sphere_area(dim: int) -> float:
    return {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}[dim]


def radial_moment_integral(kernel, dim: int, integrand, n: int = 200001) -> float:
    """S_d alpha_d int_0^2 integrand(q) q^(d-1) dq for h = 1 (composite Simpson)."""
    q = np.linspace(0.0, 2.0, n)
    y = integrand(q) * q ** (dim - 1)
    w = np.ones(n)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    integral = (q[1] - q[0]) / 3.0 * float(np.dot(w, y))
    return unit_sphere_area(dim) * kernel.alpha(dim) * integral


def viscosity_coefficient(kernel, dim: int, eta: float = 0.1) -> float:
    """C_mu of Eq. 9, derived so that the term tends to mu * laplacian(v).

    Eq. 8 with Eq. 9 gives, for one particle a and equal viscosities (mu_a = mu_b = mu, so the
    harmonic factor mu_a mu_b/(mu_a + mu_b) = mu/2),

        a_visc = sum_b (m_b / rho_a rho_b) C_mu (mu/2) (v_ab . r_ab) / (h s) gradW_ab,
        s = sqrt(r^2 + eta^2 h^2),  gradW_ab = W'(r) r_ab / r.

    Replace the sum by an integral (m_b/rho_b -> dV), put r = x_a - x_b and expand
    v_ab = v(x) - v(x - r) = (r.grad) v - (1/2) r r : grad grad v + O(r^3). The first-order
    term is odd in r and integrates to zero. The second gives

        a_visc,j = -(C_mu mu / 4 rho h) d_k d_l v_i  int r_k r_l r_i r_j W'(r) / (r s) dV.

    With int n_k n_l n_i n_j dOmega = S_d (d_kl d_ij + d_ki d_lj + d_kj d_li) / (d (d + 2)):

        a_visc = -(C_mu mu / 4 rho h) M / (d (d+2)) [laplacian(v) + 2 grad(div v)],
        M = S_d int_0^2h r^(d+2) W'(r) / s dr   (negative).

    For div v = 0 this equals (mu/rho) laplacian(v) when

        C_mu = 4 h d (d + 2) / (-M).

    h cancels (M scales as h), so C_mu is a pure number for a kernel and dimension. For
    eta -> 0, integration by parts gives -M = (d + 1) <q> h with <q> = int q W dV (h = 1),
    so C_mu -> 4 d (d + 2) / ((d + 1) <q>). For the cubic spline (Eq. 12) in 2D this gives
    C_mu = 15.01 with eta = 0.1 and 14.93 for eta -> 0 (3D: 17.00 and 16.94); the Poiseuille
    test checks the value on a lattice.
    """
    def integrand(q):
        s = np.sqrt(q * q + eta * eta)
        return np.divide(q**3 * kernel.df_np(q), s, out=np.zeros_like(q), where=s > 0)

    m = radial_moment_integral(kernel, dim, integrand)
    return 4.0 * dim * (dim + 2) / (-m)
