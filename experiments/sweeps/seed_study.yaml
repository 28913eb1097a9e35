# The seed's claim as a study: min-norm allocation against the QP over payload mass, cable length
# and the hyperplane angle. The seed hover (paper_hover_qp.yaml) with the firmware's controllers,
# 6 s simulated per run, each robot held off its neighbour by the QP's automatic hyperplane alone
# (its own given hyperplane removed) at the safety angle of the grid. Min-norm ignores the angle,
# so its runs repeat for each angle: every QP run has a min-norm twin that differs only in the
# allocation. 5 x 4 x 7 x 2 = 280 runs; docs/sweep.md has the result.
#   cabletrans sweep experiments/sweeps/seed_study.yaml
base: ../paper_hover_qp.yaml
name: seed_study
set:
  duration: 6.0
  robots[*].hyperplanes: []
  controller.qp.hyperplanes: auto
grid:
  payload.mass: [0.005, 0.01, 0.015, 0.02, 0.025]          # kg
  robots[*].cable.length: [0.5, 0.75, 1.0, 1.25]          # m, every robot's
  controller.qp.safety_angle: [5, 10, 15, 20, 25, 30, 35]  # deg
implementations: [firmware]
allocations: [min_norm, qp]
tracked_below: 5.0   # cm, RMS tracking error after settling
settle: 3.0          # s
time_limit: 120      # s per run
logs: failures
