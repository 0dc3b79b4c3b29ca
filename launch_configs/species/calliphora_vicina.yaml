# Species preset: the blowfly Calliphora vicina, dissertation Table 5-1
# (after Schilstra and van Hateren [53]). Read by fly_plant::Species.
#
# All values are SI. The dissertation's own numbers and units are given in the
# comments; accelerations given in g use standard gravity g = 9.80665 m/s^2.
# Body axes are FRD: roll x1 forward, pitch x2 right, yaw x3 down.
name: Calliphora vicina
mass_kg: 1.0e-4                           # kg        (Table 5-1: 100 mg)
inertia:                                  # about the centre of mass, body frame FRD
  ixx: 3.4e-10                            # kg m^2    roll  (Table 5-1: 3.4e-10 kg m^2)
  iyy: 7.5e-10                            # kg m^2    pitch (Table 5-1: 7.5e-10 kg m^2)
  izz: 8.8e-10                            # kg m^2    yaw   (Table 5-1 prints kg/m^2; ERRATA 10: kg m^2)
  ixy: 0.0                                # kg m^2    products of inertia, sign convention of (B-6);
  ixz: 0.0                                # kg m^2    not given in Table 5-1
  iyz: 0.0                                # kg m^2
max_angular_velocity_rad_s: 34.906585039886593        # rad/s   (Table 5-1: 2000 deg/s)
max_angular_acceleration_rad_s2: 2094.3951023931954   # rad/s^2 (Table 5-1: 1.2e5 deg/s/s)
max_horizontal_speed_m_s: 2.0             # m/s       (Table 5-1: wind tunnel 2 to 3 m/s; 2 m/s used, Sec. 5.2.2;
                                          #            cage value 1.2 m/s not used)
max_vertical_speed_m_s: 0.8               # m/s       (Table 5-1: cage 0.8 m/s)
max_horizontal_acceleration_m_s2: 19.6133 # m/s^2     (Table 5-1: 2 g)
max_vertical_acceleration_m_s2: 9.80665   # m/s^2     (Table 5-1: 1 g)
saccade:                                  # Table 5-1, for comparison with simulated saccades
  max_angle_rad: 0.87266462599716477      # rad       (< 50 deg)
  min_duration_s: 0.020                   # s         (20 ms, 3-4 wing beats)
  max_duration_s: 0.030                   # s         (30 ms)
source: dissertation Table 5-1, after Schilstra and van Hateren [53]
