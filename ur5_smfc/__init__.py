"""ur5_smfc: a simulated UR5 control stack (EKF IK + sliding mode fuzzy control) on ROS 2 Jazzy."""
