<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hand_arm_planning</name>
  <version>0.1.0</version>
  <description>Natural, collision-free reach-to-grasp motion planning for a Staubli TX90 arm with a
    Schunk SAH hand: principal motion directions for the fingers, a palm line-of-sight constraint
    and a PRM (Rosell et al., "Including virtual constraints in motion planning for anthropomorphic
    hands").</description>
  <maintainer email="maintainers@hand-arm-planning.invalid">hand_arm_planning maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_python</buildtool_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/planner.launch.py only (not needed to run the executables) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-trimesh</exec_depend>
  <!-- Not in rosdep's base keys everywhere: install from PyPI (see README). -->
  <exec_depend>python3-fcl</exec_depend>
  <exec_depend>python3-yourdfpy-pip</exec_depend>
  <exec_depend>python3-toppra-pip</exec_depend>
  <!-- numba (PyPI, compiled FK and collision/distance kernels): no rosdep key; python3-numba-pip. -->
  <exec_depend>python3-numba-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
