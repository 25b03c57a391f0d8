# Two-phase dam break with an obstacle (Koshizuka tank, paper section 3.1): air only where it
# matters, a band around the water column and a layer on the tank floor. The collapsing
# column traps air behind the obstacle and against the far wall.
# Density ratio 1000 by default; the paper's 100 with --set phases.1.rho0=10.
name: dam_break_obstacle_two_phase
dim: 2
domain:
  min: [0.0, 0.0]
  max: [0.584, 0.584]
gravity: [0.0, -9.81]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
  - name: air
    rho0: 1.0
    mu: 1.8e-5
    # with one sound speed, air under a water column compresses far more than real air, and
    # at 1000:1 the air blown up the far wall by the run-up briefly expands to about 0.2 rho0
    density_band: [0.05, 5.0]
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
air:
  phase: air
  band_h: 6
  boxes:
    - name: floor
      min: [0.146, 0.0]
      size: [0.438, 0.03]
numerics:
  dx: 0.002
  # h/dx 1.2 rather than 1.3: at 1.3 the cubic spline pairs the water (4 to 17 % of it within 0.5 dx of
  # another water particle to t = 0.3 s; 1.2: 0 to 3.8 %), and at dx = 4 mm the front before the obstacle
  # is 2.5 instead of 3.2 % off the dam break's converged front at 1000:1 (docs/validation.md, two_phase)
  h_over_dx: 1.2
  momentum: hu_adams
  mass_modification: light
  density_diffusion: 0.1
  # Light air pushed by the water can be driven through the wall layers, which no wall
  # pressure stops; a thin water film can be pressed into the obstacle's top corner. Every
  # fluid particle keeps a quarter of a spacing from the solid surfaces (inelastic contact;
  # counted as wall_contacts in summary.json), so no particle is ever deleted and both
  # masses stay exactly constant (docs/validation.md).
  wall_clearance: 0.25
  t_end: 1.0
output:
  interval: 0.02
render:                       # animation.mp4 and the stills of Koshizuka's comparison
  stills: [0.2, 0.4]
