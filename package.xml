<?xml version="1.0"?>
<package format="3">
  <name>lane_following</name>
  <version>0.1.0</version>
  <description>
    Low-resource lane following for compute-constrained automated vehicles: preprocessor, five lane
    detectors (Largest White Contour, bird's-eye + least squares, K-Means, DBSCAN, DeepLSD), a vehicle
    controller with Dataspeed-native SteeringCmd/UlcCmd and Twist modes, a closed-loop simulator of the
    Lot H course, and the paper's evaluation (reliability, comfort, speed, adaptability, time per frame).
  </description>
  <maintainer email="lane-following@users.noreply.github.com">lane_following maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <url type="website">https://github.com/benatfroemming/REU-2024-Lane-Following</url>
  <author>lane_following developers</author>

  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <build_depend>dynamic_reconfigure</build_depend>
  <build_depend>std_msgs</build_depend>
  <build_depend>sensor_msgs</build_depend>
  <build_depend>geometry_msgs</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>dynamic_reconfigure</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tornado</exec_depend>  <!-- the dashboard's web server (pip: requirements.txt) -->
  <test_depend>rostest</test_depend>
  <test_depend>rosunit</test_depend>
</package>
