# Tolerance of one joint on position, velocity and acceleration (control_msgs 5.x, Jazzy).
# 0: not given, the server's default applies; -1: no bound (the default is lifted).

string name
float64 position  # [rad] or [m]
float64 velocity  # [rad/s] or [m/s]
float64 acceleration  # [rad/s^2] or [m/s^2]
