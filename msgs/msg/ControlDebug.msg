# Internals of one step of the flight controller (dissertation §5.2.3, §5.3.2),
# for recording and plotting; published beside every /fly/wrench.

# stamp: the plant step the wrench answers (sim time). frame_id: "base_link"
# (body FLU, REP-103), the frame of every vector below.
std_msgs/Header header

# The controller is flying (false: on the ground, resting wrench).
bool active

# Commanded torque after the tanh limits, N*m, body FLU.
geometry_msgs/Vector3 torque_command

# Active damping part -K_d * omega_hat of the command, N*m, body FLU.
geometry_msgs/Vector3 torque_damping

# The body-rate estimate the damping used, rad/s, body FLU; NaN when the
# controller runs without rate feedback or has no estimate yet.
geometry_msgs/Vector3 rate_feedback

# Upward body force applied by the wings minus the commanded one after
# control allocation (App. C), N, along body +z (FLU).
float64 force_up_error

# Bank-to-turn active (§5.3.4); false: skid-to-turn.
bool bank_to_turn

# Commanded heading, rad, world ENU yaw (counter-clockwise from east).
float64 heading_command

# Commanded roll angle, rad, about body x (positive: right wing down).
float64 roll_command
