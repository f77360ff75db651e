# Chassis inclinometer (20 Hz).
std_msgs/Header header
float64 pitch_rad  # theta_z, counter-clockwise positive [rad]
