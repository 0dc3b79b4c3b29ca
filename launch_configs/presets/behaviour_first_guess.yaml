# The behaviour gains this project first chose by hand (before the fit of
# docs/chapter5.md, "The gain fit"). With them most arenas dither.
#   haltere fly --seed 1 --config launch_configs/presets/behaviour_first_guess.yaml
# (flight_sim::SimConfig subset; behaviour::BehaviourParams::first_guess().)
behaviour:
  obstacle_threshold_per_s: 1.5
  g_obs_s: 4.0
  g1: 3.0
saccade:
  hold_time_s: 0.25
