# Two Crazyflies carry a 20 g bar, 6 cm long, on 1 m cables: short against them, the seed's
# rigid case where the baseline makes the robots collide. Min-norm allocation (the seed's
# Eq. (4)) draws the two cables parallel, so the robots end as close as the attachment points,
# inside the collision distance. Python controllers on the taut-cable model.
name: bar_hover_baseline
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
  allocation: min_norm
reference:
  type: hover
  position: [0, 0, 0]
collision_distance: 0.1
on_collision: continue
