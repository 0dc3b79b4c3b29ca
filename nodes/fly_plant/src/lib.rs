//! 6DOF plant: to be written.
