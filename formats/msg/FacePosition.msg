# Shearer position system (5 Hz): where the machine is on the face, as shield control
# counts it: the distance from the maingate (the haulage odometry referenced to the
# maingate) and the shield over the machine, numbered from the maingate.
std_msgs/Header header
float64 maingate_distance_m  # chassis position from the maingate along the face [m]
uint16 shield                # shield over the machine, 1 at the maingate [-]
