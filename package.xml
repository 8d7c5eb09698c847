<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hybrid_robot_dynamics</name>
  <version>0.1.0</version>
  <description>Hybrid rigid-body robot dynamics library with ROS 2 (Jazzy) nodes, simulation CLI and bag tools.</description>
  <!-- The email must be syntactically valid: with an invalid one colcon
       silently falls back to a plain "python" package instead of ros.ament_python. -->
  <maintainer email="maintainers@example.com">hybrid_robot_dynamics maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 runtime -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <!-- Python runtime (rosdep keys from rosdistro rosdep/python.yaml) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- MCAP bag support: "mcap-ros2-support" is a rosdep key in rosdep/python.yaml
       that resolves via pip (it pulls in the "mcap" library, which has no key of
       its own). "rosbags" likewise has only a pip key (python3-rosbags-pip); it is
       left to pip via requirements.txt. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- MuJoCo (the simulated robot: hybrid_robot_dynamics/sim, hybrid_robot_sim): the key
       "python3-mujoco-pip" in rosdistro's rosdep/python.yaml resolves to pip "mujoco"
       (debian and ubuntu; on Noble rosdep needs PIP_BREAK_SYSTEM_PACKAGES=1 for pip keys). -->
  <exec_depend>python3-mujoco-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
