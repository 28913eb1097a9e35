# Three Crazyflies hold a 30 g triangular plate (cables at its corners, 15 cm from its centre)
# rolled 10 degrees, with QP allocation by the seed's Eq. (3) and automatic hyperplanes. The
# plate starts level; its attitude loop tilts it and holds it there. Python controllers on the
# taut-cable model (`physics: hybrid` flies it on MuJoCo).
name: plate_hover_qp
duration: 10.0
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
  type: hover
  position: [0, 0, 0]
  payload_attitude: [10, 0, 0]
collision_distance: 0.1
