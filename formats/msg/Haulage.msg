# Haulage drives (100 Hz): encoder speed, force from motor torque, face position from odometry.
std_msgs/Header header
float64 speed_m_s        # chassis-local horizontal velocity d_dot, Eq. (22) row 1 [m/s]
float64 force_left_n     # haulage force F_hl from motor torque [N]
float64 force_right_n    # haulage force F_hr from motor torque [N]
float64 face_position_m  # position along the face from odometry [m]
