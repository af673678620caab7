<launch>
  <!-- The whole stack (paper section IV): [simulator | camera] -> preprocessor -> lane_detector ->
       vehicle_controller -> [simulator | Dataspeed DBW].
       roslaunch lane_following lane_following.launch lane_detector:=kmeans lane:=inner
       roslaunch lane_following lane_following.launch vehicle:=dbw camera_source:=/dev/video0 -->
  <arg name="vehicle" default="sim"/>                 <!-- sim | dbw -->
  <arg name="lane_detector" default="dbscan"/>        <!-- largest_contour | lsrl | kmeans | dbscan | deeplsd -->
  <arg name="lane" default="outer"/>                  <!-- outer (ccw, 2.0 m/s) | inner (cw, 1.5 m/s) -->
  <arg name="course" default="lot_h_replica"/>        <!-- built-in name or a course YAML path -->
  <arg name="condition" default=""/>                  <!-- e.g. tree_shadows,sun_glare -->
  <arg name="speed" default="$(eval 2.0 if lane == 'outer' else 1.5)"/>
  <arg name="drive_on" default="$(eval vehicle == 'sim')"/>  <!-- a real car is armed from rqt_reconfigure -->
  <arg name="mode" default="dbw"/>                    <!-- dbw | twist -->
  <arg name="vehicle_namespace" default="/vehicle"/>  <!-- where the DBW topics live on a real car -->
  <arg name="camera_source" default="/dev/video0"/>
  <arg name="preset" default="$(find lane_following)/config/presets/course/$(arg lane_detector).yaml"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="dashboard" default="false"/>             <!-- the browser dashboard on http://127.0.0.1:8080 -->
  <arg name="dashboard_host" default="127.0.0.1"/>    <!-- another address needs dashboard_token -->
  <arg name="dashboard_port" default="8080"/>
  <arg name="dashboard_token" default=""/>
  <arg name="foxglove" default="false"/>              <!-- a Foxglove WebSocket server on ws://127.0.0.1:8765 -->
  <arg name="foxglove_port" default="8765"/>

  <!-- The cfg defaults, overridden by one preset (sections named after the nodes; src/lane_following/presets.py).
       A node refuses to start on an unknown key or an out-of-range value in its section. -->
  <rosparam command="load" file="$(arg preset)"/>

  <group if="$(eval vehicle == 'sim')">
    <node pkg="lane_following" type="simulator" name="simulator" required="true">
      <param name="course" value="$(arg course)"/>
      <param name="lane" value="$(arg lane)"/>
      <param name="conditions" value="$(arg condition)"/>
      <param name="real_time_factor" value="$(arg real_time_factor)"/>
    </node>
  </group>
  <group if="$(eval vehicle == 'dbw')">
    <node pkg="lane_following" type="camera" name="camera" required="true">
      <param name="source" value="$(arg camera_source)"/>
    </node>
  </group>

  <!-- required: a node that refuses to start (a bad preset value) or dies ends the whole launch, loudly. -->
  <node pkg="lane_following" type="preprocessor" name="preprocessor" required="true"/>
  <node pkg="lane_following" type="lane_detector" name="lane_detector" required="true">
    <param name="algorithm" value="$(arg lane_detector)"/>
  </node>
  <node pkg="lane_following" type="vehicle_controller" name="vehicle_controller" required="true">
    <param name="drive_on" value="$(arg drive_on)"/>
    <param name="speed" value="$(arg speed)"/>
    <param name="mode" value="$(arg mode)"/>
    <remap if="$(eval vehicle == 'dbw')" from="vehicle/steering_cmd" to="$(arg vehicle_namespace)/steering_cmd"/>
    <remap if="$(eval vehicle == 'dbw')" from="vehicle/ulc_cmd" to="$(arg vehicle_namespace)/ulc_cmd"/>
    <remap if="$(eval vehicle == 'dbw')" from="vehicle/enable" to="$(arg vehicle_namespace)/enable"/>
    <remap if="$(eval vehicle == 'dbw')" from="vehicle/disable" to="$(arg vehicle_namespace)/disable"/>
    <remap if="$(eval vehicle == 'dbw')" from="vehicle/dbw_enabled" to="$(arg vehicle_namespace)/dbw_enabled"/>
    <remap if="$(eval vehicle == 'dbw')" from="vehicle/steering_report" to="$(arg vehicle_namespace)/steering_report"/>
  </node>

  <!-- Not required: the stack runs on if the dashboard cannot bind its port. -->
  <node if="$(arg dashboard)" pkg="lane_following" type="dashboard" name="dashboard">
    <param name="host" value="$(arg dashboard_host)"/>
    <param name="port" value="$(arg dashboard_port)"/>
    <param name="token" value="$(arg dashboard_token)"/>
  </node>
  <node if="$(arg foxglove)" pkg="lane_following" type="foxglove_bridge" name="foxglove_bridge">
    <param name="port" value="$(arg foxglove_port)"/>
  </node>
</launch>
