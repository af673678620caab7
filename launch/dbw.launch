<launch>
  <!-- A real Dataspeed DBW vehicle (ACTor): camera -> preprocessor -> lane_detector -> vehicle_controller,
       commands on $(arg vehicle_namespace)/{steering_cmd, ulc_cmd, enable, disable}.
       Arm with: rosrun dynamic_reconfigure dynparam set /vehicle_controller drive_on true -->
  <arg name="lane_detector" default="dbscan"/>
  <arg name="lane" default="outer"/>
  <arg name="vehicle_namespace" default="/vehicle"/>
  <arg name="camera_source" default="/dev/video0"/>
  <arg name="mode" default="dbw"/>
  <arg name="preset" default="$(find lane_following)/config/presets/course/$(arg lane_detector).yaml"/>
  <include file="$(find lane_following)/launch/lane_following.launch">
    <arg name="vehicle" value="dbw"/>
    <arg name="lane_detector" value="$(arg lane_detector)"/>
    <arg name="lane" value="$(arg lane)"/>
    <arg name="vehicle_namespace" value="$(arg vehicle_namespace)"/>
    <arg name="camera_source" value="$(arg camera_source)"/>
    <arg name="mode" value="$(arg mode)"/>
    <arg name="preset" value="$(arg preset)"/>
    <arg name="drive_on" value="false"/>
  </include>
</launch>
