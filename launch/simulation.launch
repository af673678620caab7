<launch>
  <!-- The simulator alone (the Vehicle node for simulation): course, lane and start pose as arguments. -->
  <arg name="course" default="lot_h_replica"/>
  <arg name="lane" default="outer"/>
  <arg name="start_s" default="0.0"/>
  <arg name="condition" default=""/>
  <arg name="real_time_factor" default="1.0"/>
  <node pkg="lane_following" type="simulator" name="simulator" required="true">
    <param name="course" value="$(arg course)"/>
    <param name="lane" value="$(arg lane)"/>
    <param name="start_s" value="$(arg start_s)"/>
    <param name="conditions" value="$(arg condition)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
  </node>
</launch>
