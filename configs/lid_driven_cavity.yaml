# Lid-driven square cavity at Re = U L / nu = 100 (Ghia, Ghia and Shin 1982): side L = 1 m, the lid
# sliding along x at U = 1 m/s (solids[].velocity: its particles stay put), nu = 0.01 m^2/s, no gravity.
# The flow is steady from about t = 10 s; the probes average the two centre lines over 15 to 20 s.
# Particle shifting keeps the particles from clustering along the strain of the vortex, as in the
# Taylor-Green vortex: without it the centre-line velocities are 2.5 times further from Ghia's
# (docs/validation.md, section lid_driven_cavity).
name: lid_driven_cavity
dim: 2
domain:
  min: [0.0, 0.0]
  max: [1.0, 1.0]
gravity: [0.0, 0.0]
phases:
  - name: fluid
    rho0: 1.0
    mu: 0.01
solids:
  - type: box              # listed first, so the top corners move with it
    name: lid
    min: [-0.1, 1.0]
    size: [1.2, 0.1]
    velocity: [1.0, 0.0]
  - type: tank
    name: cavity
    min: [0.0, 0.0]
    size: [1.0, 1.0]
    open: [y+]
fluids:
  - phase: fluid
    min: [0.0, 0.0]
    size: [1.0, 1.0]
    pressure: zero
numerics:
  dx: 0.02                 # 50 particles across
  h_over_dx: 1.5           # viscous flows: the lattice sum of Eq. 9 matches its continuum value
  u_ref: 1.0               # the lid speed: c0 = 10 U
  artificial_viscosity: 0.0
  shifting: 6.0
  t_end: 20.0
output:
  interval: 0.5
probes:
  - name: u_vertical       # u on x = L/2
    line: [[0.5, 0.0], [0.5, 1.0]]
    n: [41]
    average: [15.0, 20.0]
  - name: v_horizontal     # v on y = L/2
    line: [[0.0, 0.5], [1.0, 0.5]]
    n: [41]
    average: [15.0, 20.0]
