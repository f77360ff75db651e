# Simulator ground truth (200 Hz): the unknown forces y_f of Eq. (3), friction and drum angles.
std_msgs/Header header
float64 F_nl      # left skid normal force [N]
float64 F_nr      # right skid normal force [N]
float64 F_xl      # left drum horizontal cutting force [N]
float64 F_xr      # right drum horizontal cutting force [N]
float64 F_yl      # left drum vertical cutting force [N]
float64 F_yr      # right drum vertical cutting force [N]
float64 T_cl      # left cutting torque [N m]
float64 T_cr      # right cutting torque [N m]
float64 F_fl      # left skid friction [N]
float64 F_fr      # right skid friction [N]
float64 theta_dl  # left drum angle [rad]
float64 theta_dr  # right drum angle [rad]
