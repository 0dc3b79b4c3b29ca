# Raw state of one haltere at one integration step, for plotting and
# debugging (dissertation Ch. 3).

# stamp: sim time of this sample. frame_id: the haltere frame the rates are
# expressed in, "haltere_right" (frame b) or "haltere_left" (frame c).
std_msgs/Header header

# Which haltere: "left" or "right".
string side

# Stroke angle gamma, rad, about the stroke-plane normal; 0 at mid-stroke
# (stalk along the frame's 3-axis).
float64 gamma

# Out-of-plane deflection theta, rad, in the haltere's own frame (eq. 3-12).
# Positive towards -f2: an anterior bend on the right haltere, a posterior bend
# on the left one.
float64 theta

# Rate of the out-of-plane deflection, d(theta)/dt, rad/s.
float64 theta_dot

# Body angular velocity in the haltere frame, rad/s, eq. (3-8):
# omega1 along the frame's 1-axis (vertical, in the stroke plane),
# omega2 along the 2-axis (stroke-plane normal),
# omega3 along the 3-axis (mid-stroke direction, in the stroke plane).
float64 omega1
float64 omega2
float64 omega3
