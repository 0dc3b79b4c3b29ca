# One decoded stroke cycle of the haltere gyro: the rate estimate of
# /haltere/imu with the span of the cycle it describes, for rate-error
# metrics (estimate against the true rate averaged over the same span).

# stamp: the middle of the stroke cycle, as the /haltere/imu sample it
# belongs to. frame_id: that sample's frame_id (body FLU, REP-103).
std_msgs/Header header

# Index of the stroke cycle, counted from 0 at the start of the run.
uint32 stroke_cycle

# Sim time of the start and the end of the stroke cycle.
builtin_interfaces/Time start
builtin_interfaces/Time end

# Stamp of the latest input sensor_msgs/Imu the sensing node had accepted
# when it published this cycle's afferents: the estimate exists from then on.
builtin_interfaces/Time available

# Decoded body angular velocity, rad/s, body FLU (as /haltere/imu).
geometry_msgs/Vector3 angular_velocity
