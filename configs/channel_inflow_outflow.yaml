# A flat open channel with an inflow region upstream and an outflow region downstream
# (paper, Fig. 1): water 0.05 m deep enters at U = 0.5 m/s, crosses a 0.6 m main region and
# leaves through the outflow region, where particles take the velocity of the fluid at the
# outlet and are deleted at its far end. After the start-up the water mass in the main region is steady and the mass
# fluxes in and out agree.
name: channel_inflow_outflow
dim: 2
domain:
  min: [0.0, 0.0]
  max: [0.6, 0.15]
gravity: [0.0, -9.81]
phases:
  - name: water
    rho0: 1000.0
    mu: 1.0e-3
solids:
  - type: box
    name: floor
    min: [-0.15, -0.02]
    size: [0.9, 0.02]
    condition: free_slip
fluids:
  - phase: water     # the main region and the outflow region start with the uniform flow
    min: [0.0, 0.0]
    size: [0.7, 0.05]
    velocity: [0.5, 0.0]
boundaries:
  inflow:
    min: [-0.1, 0.0]
    size: [0.1, 0.05]
    depth: 0.05
    velocity: 0.5
    water_phase: water
  outflow:
    min: [0.6, 0.0]
    size: [0.1, 0.15]
    velocity: extrapolate   # the flow is subcritical (Froude number 0.71)
numerics:
  dx: 0.0025
  u_ref: 1.2      # U + sqrt(g d)
  t_end: 1.0
output:
  interval: 0.05
