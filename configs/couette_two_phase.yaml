# Plane Couette flow of two layers at the real density ratio: water (1000 kg/m^3, mu 1e-3 Pa s) under air
# (1 kg/m^3, mu 1e-5 Pa s), each 0.5 mm deep, between a plate at rest and one sliding at V0 = 2.5e-5 m/s. In
# the steady state the shear stress is the same in both layers, tau = V0 / (h_w / mu_w + h_a / mu_a), so the
# velocity is linear in each with slopes tau / mu: the water's interface moves at 0.0099 V0. This checks the
# viscous coupling of the phases (Eq. 9's harmonic mean of mu) and the sliding wall as the air sees it.
name: couette_two_phase
dim: 2
domain:
  min: [0.0, 0.0]
  max: [2.5e-4, 1.0e-3]
  periodic:
    - axis: x
gravity: [0.0, 0.0]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
  - name: air
    rho0: 1.0
    mu: 1.0e-5
solids:
  - type: box
    name: fixed plate
    min: [0.0, -2.5e-4]
    size: [2.5e-4, 2.5e-4]
  - type: box
    name: sliding plate
    min: [0.0, 1.0e-3]
    size: [2.5e-4, 2.5e-4]
    velocity: [2.5e-5, 0.0]
fluids:
  - phase: water
    min: [0.0, 0.0]
    size: [2.5e-4, 5.0e-4]
    pressure: zero
  - phase: air
    min: [0.0, 5.0e-4]
    size: [2.5e-4, 5.0e-4]
    pressure: zero
numerics:
  dx: 2.5e-5
  h_over_dx: 1.5         # the lattice sum of Eq. 9 matches its continuum limit to 0.03 % (1.3: -3.3 %)
  u_ref: 2.5e-5          # V0
  artificial_viscosity: 0.0  # laminar: only the physical viscosity (Eq. 9)
  t_end: 1.0
output:
  interval: 0.1
