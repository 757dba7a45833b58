<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>quad_mavlink_bridge</name>
  <version>0.1.0</version>
  <description>pymavlink bridge between the ROS graph and an ArduPilot autopilot over serial/XBee, UDP or TCP, with a ground telemetry link; and a fake autopilot for trying it without a vehicle.</description>
  <maintainer email="maintainers@quad-vision.invalid">quad-vision maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- exactly what the package's modules import -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>quad_common</exec_depend>
  <exec_depend>quad_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <!-- not imported here: pymavlink imports it for serial / XBee links and does not depend on it -->
  <exec_depend>python3-serial</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
