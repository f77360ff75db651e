# Simulator ground truth (200 Hz): the unknown forces y_f of Eq. (3), friction and drum angles.
# Field f_nl is the paper's F_nl (ROS 2 field names are lower case), and so on.
std_msgs/Header header
float64 f_nl      # left skid normal force [N]
float64 f_nr      # right skid normal force [N]
float64 f_xl      # left drum horizontal cutting force [N]
float64 f_xr      # right drum horizontal cutting force [N]
float64 f_yl      # left drum vertical cutting force [N]
float64 f_yr      # right drum vertical cutting force [N]
float64 t_cl      # left cutting torque [N m]
float64 t_cr      # right cutting torque [N m]
float64 f_fl      # left skid friction [N]
float64 f_fr      # right skid friction [N]
float64 theta_dl  # left drum angle [rad]
float64 theta_dr  # right drum angle [rad]
