# Hydrostatic tank at rest (Adami, Hu and Adams 2012, section 6; the PySPH example):
# tank 2 x 1, water depth H = 0.9, g = 1, rho0 = 1000, c0 = 10 sqrt(g H), Re = sqrt(g H) H / nu = 100.
# After settling, p(y) = rho0 g (H - y) and the velocities decay.
name: hydrostatic
dim: 2
domain:
  min: [0.0, 0.0]
  max: [2.0, 1.0]
gravity: [0.0, -1.0]
phases:
  - name: water
    rho0: 1000.0
    mu: 8.538   # nu = sqrt(g H) H / 100
solids:
  - type: tank
    name: tank
    min: [0.0, 0.0]
    size: [2.0, 1.0]
    open: [y+]
fluids:
  - phase: water
    min: [0.0, 0.0]
    size: [2.0, 0.9]
numerics:
  dx: 0.025
  u_ref: 0.9487   # sqrt(g H): c0 = 10 sqrt(g H) as in Adami et al.
  t_end: 20.0
output:
  interval: 0.5
