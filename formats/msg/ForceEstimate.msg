# Estimator output (one message per estimator output step): forces and 1-sigma.
std_msgs/Header header
float64 F_nl
float64 F_nr
float64 F_xl
float64 F_xr
float64 F_yl
float64 F_yr
float64 T_cl
float64 T_cr
float64 sigma_F_nl
float64 sigma_F_nr
float64 sigma_F_xl
float64 sigma_F_xr
float64 sigma_F_yl
float64 sigma_F_yr
float64 sigma_T_cl
float64 sigma_T_cr
float64 nis        # normalised innovation squared of the last update
uint8 gap          # 1 when this step had no measurement (prediction only)
