# Two layers at rest in a closed tank: water (1000 kg/m^3) under air (1 kg/m^3), density
# ratio 1000 (the paper's 100 with --set phases.1.rho0=10). The interface must stay flat,
# spurious speeds small and the phases unmixed.
name: two_layer
dim: 2
domain:
  min: [0.0, 0.0]
  max: [0.4, 0.4]
gravity: [0.0, -9.81]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
  - name: air
    rho0: 1.0
    mu: 1.8e-5
solids:
  - type: tank
    name: tank
    min: [0.0, 0.0]
    size: [0.4, 0.4]
fluids:
  - phase: water
    min: [0.0, 0.0]
    size: [0.4, 0.2]
  - phase: air
    min: [0.0, 0.2]
    size: [0.4, 0.2]
numerics:
  dx: 0.005
  # At 1000:1 the paper's Eq. 8 throws the first air layer off the water in one step;
  # see docs/stability.md for the measured map that picks these.
  momentum: hu_adams
  mass_modification: light
  density_diffusion: 0.1
  u_ref: 1.981   # sqrt(2 g 0.2): the speed a disturbance of the water layer could reach
  t_end: 2.0
output:
  interval: 0.05
