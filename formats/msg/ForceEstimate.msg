# Estimator output (one message per estimator output step): forces and 1-sigma.
# Field f_nl is the paper's F_nl (ROS 2 field names are lower case), and so on.
std_msgs/Header header
float64 f_nl
float64 f_nr
float64 f_xl
float64 f_xr
float64 f_yl
float64 f_yr
float64 t_cl
float64 t_cr
float64 sigma_f_nl
float64 sigma_f_nr
float64 sigma_f_xl
float64 sigma_f_xr
float64 sigma_f_yl
float64 sigma_f_yr
float64 sigma_t_cl
float64 sigma_t_cr
float64 nis        # normalised innovation squared of the last update
uint8 gap          # 1 when this step had no measurement (prediction only)
