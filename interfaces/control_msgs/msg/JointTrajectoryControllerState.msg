# State of a joint trajectory controller (control_msgs 5.x, Jazzy); the stamp is the
# controller's update time.

std_msgs/Header header

string[] joint_names
# set point
trajectory_msgs/JointTrajectoryPoint reference
# latest measurement
trajectory_msgs/JointTrajectoryPoint feedback
# reference - feedback
trajectory_msgs/JointTrajectoryPoint error
# what the controller sends to the hardware
trajectory_msgs/JointTrajectoryPoint output

string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output
# speed scaling the trajectory runs at
float64 speed_scaling_factor
