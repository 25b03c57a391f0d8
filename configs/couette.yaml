# Start-up plane Couette flow (Morris, Fox and Zhu 1997): plates at y = 0 (at rest) and y = L = 1 mm,
# the upper one sliding along x at V0 = 2.5e-5 m/s from t = 0, nu = 1e-6 m^2/s, no body force, fluid at
# rest at t = 0. Re = V0 L / nu = 0.025; tau = nu t / L^2 = t in seconds; the steady profile is v = V0 y / L.
# A short periodic channel: the link cells wrap along x, and the plates span the period, so the sliding
# one moves only in its own plane (solids[].velocity).
name: couette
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
    size: [2.5e-4, 1.0e-3]
    pressure: zero
numerics:
  dx: 2.5e-5
  h_over_dx: 1.5         # the lattice sum of Eq. 9 matches its continuum limit to 0.03 % (1.3: -3.3 %)
  u_ref: 2.5e-5          # V0
  artificial_viscosity: 0.0  # laminar: only the physical viscosity (Eq. 9)
  t_end: 1.0
output:
  interval: 0.025
