# What the behaviour node wants beyond its geometry_msgs/Twist on /fly/cmd_vel,
# for the plant step it answers (dissertation §5.2.1, eqs. 5-5 to 5-14).
# With this message present the controller follows the dissertation's loop
# exactly (the lockstep path); without it a plain Twist steers the fly.

# stamp: the stamp of the /fly/odom sample this command answers (sim time).
# frame_id: the world frame of `direction`, "odom" (ENU, REP-103).
std_msgs/Header header

# Desired flight direction, world ENU, dimensionless: a unit vector, or zero
# (no preferred direction: hover). Its vertical part sets the climb.
geometry_msgs/Vector3 direction

# Sum of the obstacle activations sigma_obs of the three nearest obstacles,
# eq. (5-11), dimensionless; above the controller's hold threshold it latches
# the avoidance heading (saccade).
float64 sigma_obs

# Range from the fly to the target, m.
float64 target_range

# Take-off: true once the fly has smelled the target (§5.2.4); the
# controller stays on the ground while false.
bool active
