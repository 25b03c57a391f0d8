"""Pair terms of the governing equations, as Taichi functions of one pair (a, b).

Symbols follow the paper: m_b mass, rho density, p pressure, V_b = m_b/rho_b volume,
v_ab = v_a - v_b, r_ab = x_a - x_b, gradW = grad_a W_ab. Every function returns the
contribution of b to particle a; the solver sums them in one neighbour walk.
"""

import taichi as ti


# ---------------------------------------------------------------- continuity
@ti.func
def continuity_eq6(m_b, v_ab, gradW):
    """Eq. 6: drho_a/dt = sum_b m_b (v_a - v_b) . grad_a W_ab (the paper's choice)."""
    return m_b * v_ab.dot(gradW)


@ti.func
def continuity_eq5(m_b, v_b, gradW):
    """Eq. 5 as printed: drho_a/dt = -sum_b m_b v_b . grad_a W_ab (not Galilean invariant;
    kept for the stability study, the paper reports it unstable at free boundaries)."""
    return -m_b * v_b.dot(gradW)


@ti.func
def continuity_volume(rho_a, V_b, v_ab, gradW):
    """Colagrossi and Landrini (2003): drho_a/dt = rho_a sum_b V_b v_ab . grad_a W_ab."""
    return rho_a * V_b * v_ab.dot(gradW)


# ---------------------------------------------------------------- pressure gradient
@ti.func
def pressure_paper(m_a, m_b, rho_a, rho_b, p_a, p_b, gradW):
    """Eq. 8 pressure part: -(m_b/rho_a) (p_a/rho_a + p_b/rho_b) grad_a W_ab."""
    return -(m_b / rho_a) * (p_a / rho_a + p_b / rho_b) * gradW


@ti.func
def pressure_textbook(m_a, m_b, rho_a, rho_b, p_a, p_b, gradW):
    """Monaghan's symmetric form: -m_b (p_a/rho_a^2 + p_b/rho_b^2) grad_a W_ab."""
    return -m_b * (p_a / (rho_a * rho_a) + p_b / (rho_b * rho_b)) * gradW


@ti.func
def pressure_volume(m_a, m_b, rho_a, rho_b, p_a, p_b, gradW):
    """Colagrossi and Landrini (2003): -(1/rho_a) V_b (p_a + p_b) grad_a W_ab."""
    return -((m_b / rho_b) / rho_a) * (p_a + p_b) * gradW


@ti.func
def pressure_hu_adams(m_a, m_b, rho_a, rho_b, p_a, p_b, gradW):
    """Hu and Adams (2006): -(1/m_a) (V_a^2 + V_b^2) p_ab grad_a W_ab with the density-weighted
    inter-particle pressure p_ab = (rho_b p_a + rho_a p_b)/(rho_a + rho_b). Across a 1000:1
    interface p_ab is close to the light particle's pressure on both sides, so the steep
    hydrostatic gradient of the water does not act on the air. For one phase it reduces to
    the volume form. Pairwise antisymmetric: conserves momentum."""
    V_a = m_a / rho_a
    V_b = m_b / rho_b
    p_ab = (rho_b * p_a + rho_a * p_b) / (rho_a + rho_b)
    return -((V_a * V_a + V_b * V_b) / m_a) * p_ab * gradW


PRESSURE_TERMS = {"paper": pressure_paper, "textbook": pressure_textbook, "volume": pressure_volume,
                  "hu_adams": pressure_hu_adams}


# ---------------------------------------------------------------- viscosity
@ti.func
def kajtar_monaghan_scalar(rho_a, rho_b, mu_a, mu_b, vr, r2, h, eta2h2, c_mu):
    """C of Eq. 9 with -(m_b/rho_a) Pi_ab grad_a W_ab = m_b C grad_a W_ab, where

    Pi_ab = -C_mu (mu_a mu_b)/(rho_b (mu_a + mu_b)) (v_ab . r_ab) / (h sqrt(r^2 + 0.01 h^2)),
    so C = C_mu mu_ab (v_ab . r_ab) / (rho_a rho_b h sqrt(r^2 + 0.01 h^2)), symmetric in a and b
    (vr = v_ab . r_ab); mu includes the sub-grid part; C_mu is derived in kernels.viscosity_coefficient."""
    c = 0.0 * vr
    s = mu_a + mu_b
    if s > 0.0:
        c = c_mu * (mu_a * mu_b / s) * vr / (rho_a * rho_b * h * ti.sqrt(r2 + eta2h2))
    return c


@ti.func
def artificial_viscosity_scalar(rho_a, rho_b, vr, r2, alpha_c0_h, eta2h2):
    """C of Monaghan's (1992) artificial viscosity, -m_b Pi_ab grad_a W_ab = m_b C grad_a W_ab with
    Pi_ab = -alpha c0 h (v_ab . r_ab) / (rho_ab (r^2 + 0.01 h^2)), rho_ab = (rho_a + rho_b)/2, for
    approaching pairs (v_ab . r_ab < 0) only; symmetric in a and b."""
    # min(vr, 0) rather than a branch: whether a pair approaches is random in a disordered
    # cloud, and a mispredicted branch costs more than the few operations it would skip
    return alpha_c0_h * ti.min(vr, 0.0) / (0.5 * (rho_a + rho_b) * (r2 + eta2h2))


@ti.func
def viscous_kajtar_monaghan(m_b, rho_a, rho_b, mu_a, mu_b, v_ab, r_ab, r2, h, eta2h2, c_mu, gradW):
    """-(m_b/rho_a) Pi_ab grad_a W_ab with Pi_ab of Eq. 9 (kajtar_monaghan_scalar). The same term is
    used with every pressure form, so formulations differ only in the pressure and continuity terms."""
    return (m_b * kajtar_monaghan_scalar(rho_a, rho_b, mu_a, mu_b, v_ab.dot(r_ab), r2, h, eta2h2, c_mu)) * gradW


@ti.func
def artificial_viscosity_monaghan(m_b, rho_a, rho_b, v_ab, r_ab, r2, alpha_c0_h, eta2h2, gradW):
    """Monaghan (1992) artificial viscosity, -m_b Pi_ab grad_a W_ab (artificial_viscosity_scalar)."""
    return (m_b * artificial_viscosity_scalar(rho_a, rho_b, v_ab.dot(r_ab), r2, alpha_c0_h, eta2h2)) * gradW


@ti.func
def viscous_pair_scalar(rho_a, rho_b, mu_a, mu_b, vr, r2, h, eta2h2, c_mu, alpha_c0_h, av: ti.template()):
    """The scalar C of a pair of moving particles such that the Kajtar-Monaghan viscosity (Eq. 9) and,
    with ``av``, the artificial viscosity give a the acceleration m_b C grad_a W_ab and b the
    acceleration -m_a C grad_a W_ab (vr = v_ab . r_ab; both scalars are symmetric in a and b): the two
    terms above, for both ends of the pair at once."""
    c = kajtar_monaghan_scalar(rho_a, rho_b, mu_a, mu_b, vr, r2, h, eta2h2, c_mu)
    if ti.static(av):
        c += artificial_viscosity_scalar(rho_a, rho_b, vr, r2, alpha_c0_h, eta2h2)
    return c


# ---------------------------------------------------------------- density diffusion
@ti.func
def density_diffusion(delta_c0_h, V_b, rho_a, rho_b, drho_hydro_ab, r_ab, r2, eta2h2, gradW):
    """delta-SPH term of Molteni and Colagrossi (2009) with the hydrostatic density difference
    removed (Fourtakas et al. 2019):

    drho_a/dt += delta h c0 sum_b 2 ((rho_a - rho_b) - (rho_a - rho_b)_H) (r_ab . gradW)/(r^2 + 0.01 h^2) V_b,

    a discrete delta h c0 laplacian(rho - rho_H) that damps the acoustic noise of the
    continuity equation without letting hydrostatic stratification diffuse."""
    return delta_c0_h * 2.0 * ((rho_a - rho_b) - drho_hydro_ab) * r_ab.dot(gradW) / (r2 + eta2h2) * V_b


# ---------------------------------------------------------------- velocity gradient, SGS
@ti.func
def velocity_gradient(V_b, v_ab, gradW):
    """Contribution to grad v_a = sum_b V_b (v_b - v_a) (x) grad_a W_ab (row i: d v_i)."""
    return -V_b * v_ab.outer_product(gradW)


@ti.func
def smagorinsky_mu_t(rho_a, l2, grad_v):
    """mu_t = rho l^2 |S|, |S| = sqrt(2 S:S), S = (grad v + grad v^T)/2; l = Cs dx (Smagorinsky), or a
    mixing length near walls (numerics.sgs.mixing_length)."""
    S = 0.5 * (grad_v + grad_v.transpose())
    return rho_a * l2 * ti.sqrt(2.0 * (S * S).sum())
