# Rayleigh-Taylor instability, the SPH set-up of ../shared/data/rayleigh_taylor_sph_setup.csv
# (Cummins and Rudman 1999; Grenier et al. 2009): a 1 x 2 box with walls all round, heavy fluid
# (1.8) above y = 1 - 0.15 sin(2 pi x), light fluid (1.0) below, g = -1, Re = Vmax Ly / nu = 420
# with Vmax = sqrt(0.5 Ly |g|) = 1. Compare the interface at t = 1, 3, 5 with published figures.
name: rayleigh_taylor
dim: 2
domain:
  min: [0.0, 0.0]
  max: [1.0, 2.0]
gravity: [0.0, -1.0]
phases:
  - name: heavy
    rho0: 1.8
    mu: 0.008571   # nu = 4.762e-3
  - name: light
    rho0: 1.0
    mu: 0.004762
solids:
  - type: tank
    name: box
    min: [0.0, 0.0]
    size: [1.0, 2.0]
fluids:
  - phase: heavy
    min: [0.0, 0.0]
    size: [1.0, 2.0]
    where: "y > 1 - 0.15*sin(2*pi*x)"
  - phase: light
    min: [0.0, 0.0]
    size: [1.0, 2.0]
    where: "y <= 1 - 0.15*sin(2*pi*x)"
numerics:
  dx: 0.02
  u_ref: 1.0                 # Vmax
  artificial_viscosity: 0.0  # the physical viscosity (Re = 420) only
  momentum: hu_adams
  mass_modification: light
  t_end: 5.0
output:
  interval: 0.1
