"""Tait equation of state per phase with one sound speed (Eq. 10, 11).

p = B_k ((rho/rho0_k)^gamma_k - 1) + p_b,  B_k = rho0_k c0^2 / gamma_k,
and its inverse rho = rho0_k ((p - p_b)/B_k + 1)^(1/gamma_k), used for the wall density
seen by a particle of phase k. gamma = 7 for every phase (the usual case) takes an exact
power by multiplication instead of exp/log; that choice is compile-time.
"""

import numpy as np
import taichi as ti


def make_eos(gamma7: bool):
    @ti.func
    def pressure(rho, rho0, B, gamma, p_b):
        r = rho / rho0
        rg = 0.0
        if ti.static(gamma7):
            r2 = r * r
            rg = r2 * r2 * r2 * r
        else:
            rg = ti.pow(r, gamma)
        return B * (rg - 1.0) + p_b

    @ti.func
    def density(p, rho0, B, inv_gamma, p_b):
        base = ti.max((p - p_b) / B + 1.0, 1e-6)
        return rho0 * ti.pow(base, inv_gamma)

    return pressure, density


def tait_pressure_np(rho, rho0, B, gamma, p_b=0.0):
    return B * ((np.asarray(rho) / rho0) ** gamma - 1.0) + p_b


def tait_density_np(p, rho0, B, gamma, p_b=0.0):
    return rho0 * np.maximum((np.asarray(p) - p_b) / B + 1.0, 1e-6) ** (1.0 / gamma)
