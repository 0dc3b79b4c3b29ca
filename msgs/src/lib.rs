//! ROS 2 message mirrors: to be written.
