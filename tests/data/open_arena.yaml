# Test scenario of tests/tests/fly_teleop.rs: the 20 x 10 x 5 m arena of §5.2.4
# without cylinders, the fly on the ground at (1, 5) heading north, the target far
# ahead and high (never reached in the tests' few seconds), a long duration, so that
# a teleoperated or stand-in-controlled flight is not cut short.
# World frame NED, origin at a ground corner: x north along the 20 m side, y east,
# altitude up. Lengths m, angles deg, time s.
name: open arena (test)
arena:
  length_m: 20.0
  width_m: 10.0
  height_m: 5.0
start:
  x_m: 1.0
  y_m: 5.0
start_heading_deg: 0.0
target:
  x_m: 19.0
  y_m: 5.0
  altitude_m: 4.0
capture_radius_m: 0.1
fly_radius_m: 0.005
duration_s: 120.0
obstacles: []
