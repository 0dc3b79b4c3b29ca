# Parameters of the fly graph (launch_configs/fly.yaml, fly_teleop.yaml), in the
# ROS 2 params format: `node_name: ros__parameters: ...`. Nested maps give dotted
# parameter names (haltere.beat_freq_hz). A bad value stops a node at start-up
# (exit code 2), naming the parameter. Defaults not listed here are those of the
# node's parameter struct (docs/ros_gyro.md and docs/ros_fly_graph.md list them all).
#
# Free-run at real time. Lockstep runs (`haltere fly --graph`) set mode:=lockstep on
# fly_plant and lockstep:=true on the other four nodes.

/**:
  ros__parameters:
    use_sim_time: true           # time from the plant's /clock; a backward jump
                                 # (~/reset) resets every node

fly_plant:
  ros__parameters:
    use_sim_time: false          # the plant is the clock
    mode: free_run               # free_run | lockstep
    seed: 1                      # random arena (haltere fly --seed); behaviour must agree
    scenario_file: ""            # scenario YAML instead of the seed (launch_configs/scenarios/)
    species_file: ""             # species YAML; "" = Calliphora vicina (Table 5-1)
    integrator: abm4             # abm4 (the dissertation's) | rk4
    step_s: 2.5e-4               # s, plant step (5 haltere steps)
    exchange_substeps: 4         # plant steps per exchange: Imu, odometry, wrench at 1 kHz
    real_time_factor: 1.0        # sim s per wall s
    viewer_rate_hz: 100.0        # Hz, /tf and /fly/state
    wrench_timeout_s: 0.5        # s of wall time without /fly/wrench -> failsafe (hover: level, hold altitude)
    start:                       # free-run start barrier (fly_plant::runtime::free_run)
      barrier: true              # hold t = 0 until the graph is up: the first /fly/wrench ...
      wait_for_decoder: true     # ... and rate_decoding's ready on /lockstep/rate_decoding
      timeout_s: 10.0            # s of wall time, then the clock starts anyway (logged)
      republish_s: 0.1           # s, the state of t = 0 again until the first wrench
    lockstep:
      start_timeout_s: 60.0      # s, first wrench (the decoder calibrates first)
      step_timeout_s: 5.0        # s, every later wrench
      end_linger_s: 1.0          # s, stay up after the final state
      wait_for_collector: false  # true: the first step also waits for /lockstep/collector

# The Ch. 5 halteres (§5.3.3): 150 Hz beat, 300 Hz natural frequency, critical
# damping, dt = 5e-5 s, and the Ch. 5 field (110 sensilla over (0, 12.5 mrad]).
# Both gyro nodes need the same values (the decoder is calibrated for them).
haltere_sensing:
  ros__parameters:
    lockstep: false
    haltere: &haltere
      beat_freq_hz: 150.0        # Hz, f_h
      natural_freq_hz: 300.0     # Hz, f_n
      damping_ratio: 1.0         # zeta (critical)
      stroke_amplitude: 1.5707963267948966  # rad, A = pi/2 (4-1)
      setback_alpha: 0.5235987755982988     # rad, alpha = 30 deg (§4.2.1)
      dt: 5.0e-5                 # s, RK4 step (§4.2.3)
      stroke: sine               # sine (4-1) | triangle (4-2)
      model: nonlinear           # nonlinear (3-12) | linear (3-13) | linear-simple (3-14)
    campaniform: &campaniform
      count: 110                 # sensilla per field (§4.2.2)
      threshold_min: 0.0         # rad
      threshold_max: 0.0125      # rad: the Ch. 5 field (flight_sim::sensing)
      polarity: positive
    include_deflection: false    # true for decoder midstroke | demod

rate_decoding:
  ros__parameters:
    lockstep: false
    haltere: *haltere
    campaniform: *campaniform
    decoder: campaniform         # the printed (4-6)/(4-7), as haltere fly | calibrated | midstroke | demod
                                 # (the last two need include_deflection)
    frame_id: base_link

behaviour:
  ros__parameters:
    lockstep: false
    seed: 1                      # must be the plant's
    scenario_file: ""            # must be the plant's

flight_control:
  ros__parameters:
    lockstep: false
    rate_feedback: haltere       # haltere (/haltere/imu) | truth (/fly/imu/truth) | none
    allocation: ideal            # ideal | contralateral | ipsilateral-abduction | ipsilateral-moment
    saccades: implicit           # implicit (the dissertation's bank-to-turn) | motor-program
    species_file: ""             # must be the plant's
    haltere_setback_alpha: 0.5235987755982988  # rad, as the halteres'
    command_timeout_s: 0.5       # s of sim time: an older NavCommand yields to the Twist
