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
  <!-- MCAP bag support. The bag verbs import the "mcap" library at run time, and through it
       "zstandard" (zstd chunks, the default) and "lz4" (lz4 chunks). rosdistro's
       rosdep/python.yaml has no key for "mcap", "zstandard" or "lz4" (python3-zstandard and
       python3-lz4 do not exist there; base.yaml only has the C libraries liblz4/libzstd).
       The one key that brings them is "mcap-ros2-support": it resolves via pip, and that
       pip package requires "mcap", which requires "lz4" and "zstandard". So it is the
       run-time dependency that carries "mcap", although the package's code imports only
       "mcap" itself ("mcap_ros2" is used by the tests, to cross-check the files).
       "rosbags" has only a pip key (python3-rosbags-pip) and is used by tests only; it is
       left to pip via requirements.txt. -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- MuJoCo (the simulated robot: hybrid_robot_dynamics/sim, hybrid_robot_sim): the key
       "python3-mujoco-pip" in rosdistro's rosdep/python.yaml resolves to pip "mujoco"
       (debian and ubuntu; on Noble rosdep needs PIP_BREAK_SYSTEM_PACKAGES=1 for pip keys). -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <!-- identify (hybrid_robot_dynamics/identification): scipy for the zero-phase filters
       ("python3-scipy", an apt key in rosdistro's rosdep/python.yaml), cvxpy for the
       physically consistent fit and the Clarabel solver it calls. rosdep/python.yaml has no
       apt key for cvxpy and no key at all for clarabel: "python3-cvxpy-pip" resolves to pip
       "cvxpy" (debian, fedora, ubuntu), and pip's cvxpy requires "clarabel" (and scipy), so
       that one key brings the solver too, as "mcap-ros2-support" brings "mcap" above. -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-cvxpy-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
