# The plate of plate_hover_qp.yaml, held rolled 10 degrees, carried along a figure-8 (0.4 m by
# 0.2 m in 10 s) that ramps up from hovering over 4 s: QP allocation by the seed's Eq. (3) with
# automatic hyperplanes. Python controllers on the taut-cable model.
name: plate_figure8_qp
duration: 20.0
payload:
  type: rigid
  mass: 0.03
  inertia: [1.7e-4, 1.7e-4, 3.4e-4]   # kg m^2: a 15 cm disk's, about its principal axes
  position: [0, 0, 0]
robots:
  - name: cf1
    attachment: [0.15, 0.0, 0.0]
    cable: {length: 1.0, angles: {from_vertical: 7, azimuth: 0}}
  - name: cf2
    attachment: [-0.075, 0.1299, 0.0]
    cable: {length: 1.0, angles: {from_vertical: 7, azimuth: 120}}
  - name: cf3
    attachment: [-0.075, -0.1299, 0.0]
    cable: {length: 1.0, angles: {from_vertical: 7, azimuth: 240}}
controller:
  allocation: qp
  qp:
    hyperplanes: auto
reference:
  type: figure8
  center: [0, 0, 0]
  amplitude: [0.4, 0.2]
  period: 10.0
  ramp: 4.0
  payload_attitude: [10, 0, 0]
collision_distance: 0.1
