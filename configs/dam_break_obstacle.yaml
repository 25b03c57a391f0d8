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
  # h/dx 1.2 as in the dam break (1.3 pairs here: 22 to 27 % of the water with another particle within
  # 0.5 dx in the collapse; 1.2: 0.4 to 4.8 %). At 1.2 a film particle leaving the far wall lost the wall's
  # share of its support through Eq. 6 and stopped the run at t = 0.347 s (0.498 rho0); wall_separation
  # isolated leaves parting wall pairs out of Eq. 6 for such particles only (fluid share of the support
  # below 0.5), and the front before the obstacle is the same as with Eq. 6 (docs/validation.md, two_phase)
  h_over_dx: 1.2
  wall_separation: isolated
  t_end: 1.0
output:
  interval: 0.02
