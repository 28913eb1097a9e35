# One Crazyflie without payload: the single-robot geometric controller (Lee 2010) answers a
# 1 m step in x: it starts hovering at [0, 0, 1] and the reference jumps to [1, 0, 1].
name: single_cf_step
duration: 6.0
robots:
  - name: cf1
    position: [0, 0, 1]
reference:
  type: hover
  position: [1, 0, 1]
