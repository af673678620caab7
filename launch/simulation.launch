<launch>
  <!-- The simulator alone (the Vehicle node for simulation): course, lane and start pose as arguments. -->
  <arg name="course" default="lot_h_replica"/>
  <arg name="lane" default="outer"/>
  <arg name="start_s" default="0.0"/>
  <arg name="condition" default=""/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="sync" default="false"/>                  <!-- wait for the controller after each frame (/use_sim_time) -->
  <arg name="dashboard" default="true"/>              <!-- the browser dashboard on http://127.0.0.1:8080 -->
  <arg name="dashboard_port" default="8080"/>
  <node pkg="lane_following" type="simulator" name="simulator" required="true">
    <param name="course" value="$(arg course)"/>
    <param name="lane" value="$(arg lane)"/>
    <param name="start_s" value="$(arg start_s)"/>
    <param name="conditions" value="$(arg condition)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="sync_to_controller" value="$(arg sync)"/>
  </node>
  <node if="$(arg dashboard)" pkg="lane_following" type="dashboard" name="dashboard">
    <param name="port" value="$(arg dashboard_port)"/>
  </node>
</launch>
