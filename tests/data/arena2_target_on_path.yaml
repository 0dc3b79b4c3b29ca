# Test scenario of tests/tests/fly_graph.rs: random arena 2 (`haltere fly --seed 2`)
# with the target moved onto the fly's path, so that the flight ends by reaching
# it inside an exchange step (0.94 s with haltere feedback, 1.26 s without).
# haltere flight scenario (dissertation §5.2.4). World frame NED, origin at a ground
# corner: x north along the 20 m side, y east, altitude up. Lengths m, angles deg, time s.
name: random arena 2 with the target on the path (test)
seed: 2
arena:
  length_m: 20.0
  width_m: 10.0
  height_m: 5.0
start:
  x_m: 1.0
  y_m: 6.525362917402306
start_heading_deg: 0.0
target:
  x_m: 2.4319973923904477
  y_m: 6.803876974579614
  altitude_m: 0.9567273331389023
capture_radius_m: 0.3
fly_radius_m: 0.005
duration_s: 2.0
obstacles:
- x_m: 3.8180450808158795
  y_m: 3.4017061828683364
  radius_m: 0.34433093449720786
- x_m: 3.189860885432114
  y_m: 5.789890952899735
  radius_m: 0.20753764286752882
- x_m: 4.7785490634252525
  y_m: 3.8001149989728806
  radius_m: 0.2327955114481304
- x_m: 6.834725842364026
  y_m: 7.2099118238841085
  radius_m: 0.3692272072753988
- x_m: 12.11016631188857
  y_m: 8.416093940004128
  radius_m: 0.38047724585384
- x_m: 10.029731811991585
  y_m: 9.075636027553674
  radius_m: 0.15003979910533932
- x_m: 9.581110433358266
  y_m: 5.00063254701182
  radius_m: 0.270234313905928
- x_m: 11.144901529060283
  y_m: 5.366346208237136
  radius_m: 0.11187851606917361
- x_m: 5.140439841390778
  y_m: 9.80598030632115
  radius_m: 0.11385795308115532
- x_m: 12.143981626109458
  y_m: 2.9029460726740512
  radius_m: 0.14541713096946632
- x_m: 2.770977782265569
  y_m: 6.449154429144287
  radius_m: 0.1644439594837569
- x_m: 2.9540072375492077
  y_m: 7.456582841983806
  radius_m: 0.2741717217629518
- x_m: 8.012582869756654
  y_m: 8.213819498449482
  radius_m: 0.1835491357032384
