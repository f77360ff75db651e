# Inertial navigation (100 Hz): chassis-local vertical velocity h_dot, Eq. (22) row 2.
std_msgs/Header header
float64 vertical_m_s  # [m/s]
