# Start-up plane Poiseuille flow (Morris, Fox and Zhu 1997): plates at y = 0 and y = L = 1 mm,
# nu = 1e-6 m^2/s, body force F = 2e-4 m/s^2 along x, fluid at rest at t = 0.
# Steady centreline speed F L^2 / (8 nu) = 2.5e-5 m/s; tau = nu t / L^2 = t in seconds.
# A short periodic channel: the link cells wrap along x.
name: poiseuille
dim: 2
domain:
  min: [0.0, 0.0]
  max: [2.5e-4, 1.0e-3]
  periodic:
    - axis: x
gravity: [2.0e-4, 0.0]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
solids:
  - type: tank
    name: plates
    min: [0.0, 0.0]
    size: [2.5e-4, 1.0e-3]
    open: [x-, x+]
fluids:
  - phase: water
    min: [0.0, 0.0]
    size: [2.5e-4, 1.0e-3]
    pressure: zero
numerics:
  dx: 2.5e-5
  h_over_dx: 1.5         # the lattice sum of Eq. 9 matches its continuum limit to 0.03 % (1.3: -3.3 %)
  u_ref: 2.5e-5          # F L^2 / (8 nu)
  artificial_viscosity: 0.0  # laminar: only the physical viscosity (Eq. 9)
  t_end: 1.0
output:
  interval: 0.025
