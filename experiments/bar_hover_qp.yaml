# Two Crazyflies carry a 20 g bar, 6 cm long, on 1 m cables: short against them, the seed's
# rigid case where the baseline makes the robots collide. QP allocation by the seed's Eq. (3)
# with automatic hyperplanes keeps them apart: each cable leans out by the safety angle.
# Python controllers on the taut-cable model.
name: bar_hover_qp
duration: 10.0
payload:
  type: rigid
  mass: 0.02
  inertia: [1.0e-7, 6.0e-6, 6.0e-6]   # kg m^2: a thin 6 cm bar along body x
  position: [0, 0, 0]
robots:
  - name: cf1
    attachment: [0.03, 0.0, 0.0]
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: 0}}
  - name: cf2
    attachment: [-0.03, 0.0, 0.0]
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: 180}}
controller:
  allocation: qp
  qp:
    hyperplanes: auto
reference:
  type: hover
  position: [0, 0, 0]
collision_distance: 0.1
on_collision: continue
