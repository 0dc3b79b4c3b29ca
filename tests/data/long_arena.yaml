# Test scenario of tests/tests/restarts.rs: a 60 x 10 x 5 m arena without
# cylinders, the fly on the ground at (1, 5) heading north, the target 54 m
# ahead at 1 m altitude (the behaviour node gets olfactory_range_m 100 so that
# it takes off): the flight lasts far longer than the test's 30 s.
# World frame NED, origin at a ground corner: x north along the 60 m side, y east,
# altitude up. Lengths m, angles deg, time s.
name: long arena (test)
arena:
  length_m: 60.0
  width_m: 10.0
  height_m: 5.0
start:
  x_m: 1.0
  y_m: 5.0
start_heading_deg: 0.0
target:
  x_m: 55.0
  y_m: 5.0
  altitude_m: 1.0
capture_radius_m: 0.1
fly_radius_m: 0.005
duration_s: 120.0
obstacles: []
