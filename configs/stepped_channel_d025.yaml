# Skimming flow over a stepped channel at 15.9 degrees (1V:3.5H; paper section 4, after
# Yasuda, Takahashi and Ohtsu 2004): inflow depth d = 2.5 cm.
#
# Steps: height s = 0.05 m and tread l = 3.5 s = 0.175 m, the smaller step of the 15.9 degree
# University of Queensland chute (../shared/data/stepped_chute_uq_15.9deg_geometry.csv). The
# inflow enters at critical depth (U = sqrt(g d)), as over the crest of a chute, so
# dc = d and S/dc = 2.0: beyond Ohtsu et al.'s skimming limit (S/dc)_s = 0.946 at this slope,
# so the correlations predict nappe-type flow here, while the paper reports this depth as
# skimming type B (its steps must have been lower; their height is not given). The same
# steps are kept for the three depths. Both s and l are whole numbers of dx.
#
# Stage 1 (open): a column of water at rest on the top step, fed by an inflow region,
# flows over the steps into an outflow region. Stage 2 (periodic): the two steps in the
# main region form a period with a vertical shift of two step heights, as in the paper.
# Air is computed only near the water: in the step cavities, around the column and above
# the inflow.
name: stepped_channel_d025
dim: 2
domain:                       # the main region: two steps (one period)
  min: [0.0, -0.15]
  max: [0.35, 0.1]
  periodic:
    - axis: x
      shift: [0.0, 0.1]       # leaving downstream, re-entering upstream two steps higher
gravity: [0.0, -9.81]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
  - name: air
    rho0: 10.0                # density ratio 100, the paper's for this flow (section 4)
    mu: 1.8e-5
    density_band: [0.2, 5.0]
solids:
  - type: steps
    name: chute
    origin: [0.0, 0.0]        # first riser; the top step (a flat) lies upstream of it
    step_height: 0.05
    step_length: 0.175        # 3.5 s: slope atan(1/3.5) = 15.9 degrees
    count: 3
    upstream: 0.45
    downstream: 0.3
fluids:
  - phase: water              # the column at rest on the top step
    min: [-0.35, 0.0]
    size: [0.35, 0.025]
air:
  phase: air
  band_h: 5
  # air follows the water surface: new air on free nodes next to the water every 20 steps,
  # so the cavities and the voids that open in the water hold air, not empty space; only where
  # the particles fill less than half of a node's support, since in disordered water many nodes
  # lie 0.9 dx from every particle and air put there stays between the water's particles;
  # and only on nodes connected to open space, so a void enclosed by water (narrower than about
  # 4h: air.refill_open's description) stays a void (here
  # the cavities hold air open to the nappes, and dw/dc, Y90/dc and Ce of a run to t = 4 s moved
  # by at most 0.033: docs/validation.md, section stepped_channel). The 8 and 18 cm configs do
  # not refill: there the refill lowered the friction (section stepped_channel_norefill)
  refill_every: 20
  refill_max_fill: 0.5
  refill_open: true
  boxes:                      # the cavities below the line of the step edges
    - {name: cavity 1, min: [0.0, -0.05], size: [0.175, 0.05]}
    - {name: cavity 2, min: [0.175, -0.1], size: [0.175, 0.05]}
    - {name: cavity 3, min: [0.35, -0.15], size: [0.3, 0.05]}
boundaries:
  inflow:
    min: [-0.45, 0.0]
    size: [0.1, 0.04]
    depth: 0.025
    velocity: 0.4952          # sqrt(g d)
    water_phase: water
    air_phase: air
  outflow:
    min: [0.35, -0.15]
    size: [0.3, 0.35]
  stages:
    - {t: 0.0, mode: open}
    - {t: 1.5, mode: periodic}
probes:
  - name: step_centre
    line: [[0.0875, -0.04875], [0.0875, 0.03]]
    n: [31]
    every: 20
    average: [2.5, 4.0]
numerics:
  dx: 0.0025
  u_ref: 1.5                  # water falling two steps: sqrt(2 g 2 s) = 1.4 m/s
  momentum: hu_adams
  mass_modification: light
  density_diffusion: 0.1
  wall_repulsion: 0.5         # keeps water pressed by the air out of the treads (docs/validation.md)
  guard:
    remove_escaped: [air]
  t_end: 4.0
output:
  interval: 0.02
render:                       # animation.mp4 and stills at the end of the run
  stills: [0.5, 1.5, 4.0]
