# The plate of plate_hover_qp.yaml lifted from the floor: a 30 g triangular plate, 1 cm thick,
# lies on the ground with the three Crazyflies beside it, their 1 m cables slack. They take
# off on the single-robot controller to their formation points above its corners, the cables
# come taut, they switch to the rigid payload's cascade (QP allocation by the seed's Eq. (3),
# automatic hyperplanes), and the plate is lifted off the ground, its position and attitude
# blended from where it lay onto the hover at [0, 0, 0.5] m rolled 10 degrees; after the hover
# they switch back and land, the plate set down first. Python controllers on the hybrid
# physics (MuJoCo: the plate's contact shape is its corners' triangle, 2 payload.radius thick).
name: plate_lift_qp
duration: 4.0
physics: hybrid
ground: {height: 0.0}
payload:
  type: rigid
  mass: 0.03
  radius: 0.005                       # m: half the plate's thickness
  inertia: [1.7e-4, 1.7e-4, 3.4e-4]   # kg m^2: a 15 cm disk's, about its principal axes
  position: [0, 0, 0.005]             # lying flat on the floor
robots:
  - name: cf1
    attachment: [0.15, 0.0, 0.0]
    position: [0.5, 0.0, 0.015]       # on the floor beside its corner, its cable slack
    cable: {length: 1.0, angles: {from_vertical: 7, azimuth: 0}}
  - name: cf2
    attachment: [-0.075, 0.1299, 0.0]
    position: [-0.25, 0.433, 0.015]
    cable: {length: 1.0, angles: {from_vertical: 7, azimuth: 120}}
  - name: cf3
    attachment: [-0.075, -0.1299, 0.0]
    position: [-0.25, -0.433, 0.015]
    cable: {length: 1.0, angles: {from_vertical: 7, azimuth: 240}}
controller:
  allocation: qp
  qp:
    hyperplanes: auto
reference:
  type: hover
  position: [0, 0, 0.5]
  payload_attitude: [10, 0, 0]
collision_distance: 0.1
flight:
  mocap: {type: mock}
  takeoff: {duration: 3.0}
  taut: {tolerance: 0.05, hold: 0.5, timeout: 10.0}
  transition: 2.0
  hold: 1.0
  land: {speed: 0.3}
