# Cutter drives (100 Hz): drum angle and speed from the drive encoders, drive torque at the drum.
std_msgs/Header header
float64 angle_left_rad     # theta_dl, wrapped to [0, 2 pi) [rad]
float64 angle_right_rad    # theta_dr, wrapped to [0, 2 pi) [rad]
float64 speed_left_rad_s   # theta_dl_dot [rad/s]
float64 speed_right_rad_s  # theta_dr_dot [rad/s]
float64 torque_left_nm     # drive torque T_dl reflected to the drum [N m]
float64 torque_right_nm    # drive torque T_dr reflected to the drum [N m]
