# Dam break with an obstacle (Koshizuka, Tamako and Oka 1995; Koshizuka and Oka 1996):
# the column L x 2L (L = 0.146 m) at the left wall of a 4L x 4L tank, and a 0.024 m x 0.048 m
# obstacle on the floor at x = 2L = 0.292 m (../shared/data/koshizuka_1995_obstacle_geometry.csv).
# The published comparison is free-surface snapshots at about t = 0.2 s and 0.4 s.
name: dam_break_obstacle
dim: 2
domain:
  min: [0.0, 0.0]
  max: [0.584, 0.584]
gravity: [0.0, -9.81]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
solids:
  - type: tank
    name: tank
    min: [0.0, 0.0]
    size: [0.584, 0.584]
  - type: box
    name: obstacle
    min: [0.292, 0.0]
    size: [0.024, 0.048]
fluids:
  - phase: water
    min: [0.0, 0.0]
    size: [0.146, 0.292]
numerics:
  dx: 0.002
  # h/dx stays 1.3 although the cubic spline pairs here (22 to 27 % of the water with another particle
  # within 0.5 dx in the collapse; 1.2: 0.4 to 4.8 %): at 1.2 a film particle leaving the far wall
  # expanded to 0.498 rho0 and stopped the run at t = 0.347 s, and density diffusion 0.1 got it to 1 s
  # only with free-surface densities down to 0.515 rho0; numerics.wall_separation: free got it to 1 s but
  # moved the front ahead of the converged one (docs/validation.md, two_phase)
  h_over_dx: 1.3
  t_end: 1.0
output:
  interval: 0.02
