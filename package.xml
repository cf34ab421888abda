<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ur5_smfc</name>
  <version>0.1.0</version>
  <description>
    Simulated UR5 control stack on ROS 2 Jazzy: EKF inverse kinematics and a 1 kHz
    sliding mode fuzzy controller (Khanesar and Branson, 2022), a simulated UR5 hardware
    node, MCAP recording and offline analysis.
  </description>
  <maintainer email="dev@ur5-smfc.local">ur5_smfc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- tf2_msgs and control_msgs have no wheel: scripts/venv.sh builds them from interfaces/
       (Jazzy's definitions); the bags carry tf2_msgs/TFMessage on /tf and /tf_static, the
       controller serves control_msgs' FollowJointTrajectory and JointTrajectoryControllerState -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- ur5_smfc.sweep also needs dask[distributed] and pyarrow (setup.py): rosdep has no key
       for either, so they come from pip. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
