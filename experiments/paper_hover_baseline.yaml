# The seed paper's hover example (Sec. IV-B.2) with the baseline min-norm allocation:
# two 34 g Crazyflies carry a 10 g point mass on 1 m cables. The cables start 35 degrees
# from vertical in the y-z plane (cf1 on +y, cf2 on -y); the payload rests at the origin and
# must hover there. Min-norm splits the payload weight equally, so both robots end up straight
# above the payload and collide: the failure the seed's QP allocation removes.
name: paper_hover_baseline
duration: 10.0
payload:
  mass: 0.010
  position: [0, 0, 0]
  velocity: [0, 0, 0]
robots:
  - name: cf1
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: 90}}
  - name: cf2
    cable: {length: 1.0, angles: {from_vertical: 35, azimuth: -90}}
controller:
  allocation: min_norm
  payload_acceleration: reference
reference:
  type: hover
  position: [0, 0, 0]
collision_distance: 0.1
on_collision: continue
