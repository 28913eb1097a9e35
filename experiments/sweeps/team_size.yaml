# The seed's claim over team size: 2 to 6 robots in a ring (robots.count: the seed's first robot
# copied, evenly spaced in azimuth, the QP's automatic hyperplanes at the ring's safety angle),
# min-norm against the QP, over payload mass and cable length; 6 s simulated per run with the
# firmware's controllers. 5 x 5 x 2 x 2 = 100 runs; docs/sweep.md has the result.
#   cabletrans sweep experiments/sweeps/team_size.yaml
base: ../paper_hover_qp.yaml
name: team_size
set:
  duration: 6.0
grid:
  robots.count: [2, 3, 4, 5, 6]
  payload.mass: [0.01, 0.02, 0.03, 0.04, 0.05]   # kg
  robots[*].cable.length: [0.5, 1.0]             # m
implementations: [firmware]
tracked_below: 5.0
settle: 3.0
time_limit: 120
logs: failures
