<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>followme_nodes</name>
  <version>0.1.0</version>
  <description>Thin rclpy nodes for FollowMe: master, slave, MAVLink bridge, mcap recorder and replay, and the followme command line.</description>
  <maintainer email="followme@example.com">FollowMe developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>followme_core</exec_depend>
  <exec_depend>followme_msgs_py</exec_depend>
  <exec_depend>followme_sim</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-fastkml</exec_depend>
  <exec_depend>python3-foxglove-sdk</exec_depend>
  <exec_depend>python3-geojson</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pygeoif</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
