# Lockstep progress of one loop node (docs/ros.md, "Lockstep"): this node has
# finished with every input up to the plant step `header.stamp`, and has
# published `outputs` data messages since it started (or since its last reset).
# A consumer that has received that many data messages from it has all of
# its output for the step, whatever the order DDS delivered the topics in.

# stamp: the plant step (sim time) the node has finished with. frame_id: the
# node's name.
std_msgs/Header header

# Input data messages the node has processed since its start, dimensionless
# (for rate_decoding: afferent pairs).
uint64 inputs

# Data messages the node has published since its start, dimensionless (for
# haltere_sensing: afferent pairs; for rate_decoding: /haltere/imu samples).
uint64 outputs
