# Raw strain gauges (200 Hz), tensile positive. Force = K_eps * strain, Eq. (23).
std_msgs/Header header
float64 chassis_microstrain    # epsilon_c [1e-6]
float64 arm_left_microstrain   # epsilon_l [1e-6]
float64 arm_right_microstrain  # epsilon_r [1e-6]
