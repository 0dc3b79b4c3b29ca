# Campaniform afferent spikes of one haltere's sensillum field over one
# stroke cycle (or one batch of integration steps), sampled on the haltere
# sensing node's fixed integration step.
#
# Integration step k (k = 0 .. len(spike_counts) - 1) covers the sim time
#   t_k = header.stamp + k * dt   (s)
# spike_counts and stroke_phase have one entry per step and the same length;
# theta and theta_dot are either empty (the sensing node's default) or of
# that length too.

# stamp: sim time t_0 of step 0 (the first sample described), not the
# publish time. frame_id: the haltere frame, "haltere_right" (frame b) or
# "haltere_left" (frame c).
std_msgs/Header header

# Which haltere: "left" or "right".
string side

# Index of the stroke cycle these steps belong to, counted from 0 at the start
# of the run (dimensionless).
uint32 stroke_cycle

# Integration step, s (> 0). Step k is at header.stamp + k * dt.
float64 dt

# Number of campaniform sensilla in the field (dimensionless). spike_counts[k]
# is at most num_sensilla times the spikes one sensillum can fire in one step.
uint32 num_sensilla

# Wing-beat (stroke) frequency of the halteres, Hz (> 0), the sensing
# side's haltere.beat_freq_hz; 0: not stated by the sender. The decoder
# refuses afferents whose beat frequency differs from its calibration's.
float64 beat_freq_hz

# Hash of every haltere and campaniform-field setting the afferents were
# produced with (haltere_sensing::settings_hash: FNV-1a 64 of the settings),
# so that the decoder can refuse afferents from a sensing side whose settings
# differ from those it was calibrated for; 0: not stated by the sender.
uint64 settings_hash

# Spikes fired by the whole field during step k, summed over all sensilla
# (count per step).
uint16[] spike_counts

# Stroke phase at step k, rad, in [0, 2*pi): omega_h * t mod 2*pi, the argument
# of the stroke profiles (4-1)/(4-2). 0 is mid-stroke on the upstroke
# (gamma = 0, d(gamma)/dt > 0), pi is mid-stroke on the downstroke.
float64[] stroke_phase

# Out-of-plane deflection theta at the END of step k, rad, eq. (3-12), in the
# haltere's OWN frame (positive = anterior on the right, posterior on the
# left), the convention of HaltereState.theta: the deflection the field was
# stepped with for spike_counts[k], before the left field's mirroring.
# Empty unless the sensing node's include_deflection parameter is true (the
# midstroke and demod decoders need it).
float64[] theta

# d(theta)/dt at the end of step k, rad/s, own frame; empty exactly when
# theta is.
float64[] theta_dot

# Specific force of the latest input Imu accepted when this message was
# published (its sensor_msgs/Imu linear_acceleration), m/s^2, body FLU
# (REP-103), so that the decoder can pass it on without subscribing to the
# input itself.
geometry_msgs/Vector3 linear_acceleration

# That Imu's linear_acceleration_covariance, (m/s^2)^2, row-major about the
# FLU axes, with the sensor_msgs/Imu conventions: element 0 = -1 means the
# input did not provide a linear acceleration (then linear_acceleration is
# zero), all zeros means provided with unknown covariance.
float64[9] linear_acceleration_covariance

# Stamp of that Imu, the latest one accepted when this message was
# published (sim time): the cycle's afferents exist from then on. Lockstep
# uses it to know at which plant step the decoded estimate becomes available.
builtin_interfaces/Time input_stamp
