<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>promp_predictor</name>
  <version>0.1.0</version>
  <description>Online prediction of the goal and path of human reaching movements with Probabilistic Movement Primitives, from OptiTrack wrist poses.</description>
  <maintainer email="dev@promp-predictor.local">promp_predictor developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- The launch files (launch/): launch and launch_ros for the Python ones; launch_xml reads
       the XML ones; ros2launch is `ros2 launch`. -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_xml</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- fastdtw has no rosdep key that installs it: rosdistro's python-fastdtw-pip installs the
       PyPI package python-fastdtw, another project, and fastdtw's own C++ extension builds only
       from its .pyx with Cython and numpy present. docs/ros.md gives the pip line;
       test/test_packaging.py checks every key here against rosdistro's rosdep files. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
