# Ranging-arm hydraulics (100 Hz): cylinder moment from pressure, arm angle sensor.
std_msgs/Header header
float64 moment_left_nm       # M_rl about the left arm pivot [N m]
float64 moment_right_nm      # M_rr about the right arm pivot [N m]
float64 arm_angle_left_rad   # beta_l, chassis-local [rad]
float64 arm_angle_right_rad  # beta_r, chassis-local [rad]
