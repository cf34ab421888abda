# control_msgs (Jazzy, 5.x): the interfaces of ur5_smfc's FollowJointTrajectory action and
# controller state, built at set-up by scripts/venv.sh from the rosidl wheels.
cmake_minimum_required(VERSION 3.10)
project(control_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/JointTolerance.msg"
  "msg/JointComponentTolerance.msg"
  "msg/JointTrajectoryControllerState.msg"
  "action/FollowJointTrajectory.action"
  DEPENDENCIES action_msgs builtin_interfaces std_msgs trajectory_msgs
)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
