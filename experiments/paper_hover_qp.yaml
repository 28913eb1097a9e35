# The seed paper's hover example (Sec. IV-B.2) with its QP cable-force allocation: the same
# team as paper_hover_baseline.yaml, plus the seed's hyperplanes (Eq. 12, zero offset), each
# 20 degrees from the payload's z axis. cf1 must keep its cable force on the +y side, cf2 on
# the -y side, so the robots settle about 0.68 m apart instead of colliding.
name: paper_hover_qp
duration: 10.0
payload:
  mass: 0.010
  position: [0, 0, 0]
  velocity: [0, 0, 0]
robots:
  - name: cf1
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: 90}}
    hyperplanes:
      - {normal: [0.0194, -0.1091, 0.04], offset: 0.0}
  - name: cf2
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: -90}}
    hyperplanes:
      - {normal: [-0.0194, 0.1091, 0.04], offset: 0.0}
controller:
  allocation: qp
  payload_acceleration: reference
  qp:
    hyperplanes: given
reference:
  type: hover
  position: [0, 0, 0]
collision_distance: 0.1
on_collision: continue
