<launch>
  <!-- The whole stack (paper section IV): [simulator | camera] -> preprocessor -> lane_detector ->
       vehicle_controller -> [simulator | Dataspeed DBW].
       roslaunch lane_following lane_following.launch lane_detector:=kmeans lane:=inner
       roslaunch lane_following lane_following.launch vehicle:=dbw camera_source:=/dev/video0
       The original REU code's arguments work here too (vehicle_namespace, preprocessor, lane_detector,
       lane_name, measure_comfort; follow_lane_one_car.launch is this file with the original's defaults). -->
  <arg name="vehicle" default="sim"/>                 <!-- sim | dbw -->
  <arg name="lane_detector" default="dbscan"/>        <!-- largest_contour | lsrl | kmeans | dbscan | deeplsd | birdseye_track -->
  <arg name="lane" default="outer"/>                  <!-- outer (ccw, 2.0 m/s) | inner (cw, 1.5 m/s) -->
  <!-- lane_name: the original's names (northbound = inner, eastbound = outer) or ours; empty = lane -->
  <arg name="lane_name" default=""/>
  <arg name="lane_" value="$(eval {'northbound': 'inner', 'eastbound': 'outer'}.get(lane_name, lane_name) if lane_name else lane)"/>
  <arg name="course" default="lot_h_replica"/>        <!-- built-in name or a course YAML path -->
  <arg name="condition" default=""/>                  <!-- e.g. tree_shadows,sun_glare -->
  <arg name="speed" default="$(eval 2.0 if lane_ == 'outer' else 1.5)"/>
  <arg name="drive_on" default="$(eval vehicle == 'sim')"/>  <!-- a real car is armed from rqt_reconfigure -->
  <arg name="mode" default="dbw"/>                    <!-- dbw | twist -->
  <!-- vehicle_namespace: every node and topic under it (the original's robot1 / actor1 / actor2); / = none -->
  <arg name="vehicle_namespace" default="/"/>
  <!-- dbw_namespace: where the DBW topics live, relative to vehicle_namespace (Dataspeed's default: vehicle) -->
  <arg name="dbw_namespace" default="vehicle"/>
  <arg name="camera_source" default="/dev/video0"/>
  <!-- preset: a setting (course, highway, reu, beyond) or a YAML file -->
  <arg name="preset" default="course"/>
  <arg name="preset_file" value="$(eval preset if preset.endswith(('.yaml', '.yml')) else
       find('lane_following') + '/config/presets/' + preset + '/' + lane_detector + '.yaml')"/>
  <!-- preprocessor: generic | easy_birdseye | crop_only | passthrough; empty = the preset's preprocessor_mode -->
  <arg name="preprocessor" default=""/>
  <!-- true: preprocessor + lane_detector in one process (node lane_pipeline, named lane_detector; the
       preprocessor's cfg stays at preprocessor/): one hop and one image message less a frame -->
  <arg name="fused" default="false"/>
  <arg name="measure_comfort" default="false"/>       <!-- comfort_metrics node + a rosbag of its topics -->
  <arg name="bag_prefix" default="$(env HOME)/lane_follow_comfort"/>  <!-- rosbag record -o prefix -->
  <arg name="gps_topic" default="$(arg dbw_namespace)/gps/fix"/>       <!-- NavSatFix (the Piksi's fix on the car) -->
  <arg name="imu_topic" default="$(arg dbw_namespace)/imu/data_raw"/>  <!-- sensor_msgs/Imu -->
  <!-- dbw_driver: auto = start dbw_driver_launch when its package is installed; true = required; false = never
       (dbw.launch and follow_lane_one_car.launch: auto on the car, as the original) -->
  <arg name="dbw_driver" default="false"/>
  <arg name="dbw_driver_launch" default="dbw_polaris_can/launch/dbw.launch"/>  <!-- PACKAGE/path or an absolute path -->
  <arg name="rqt_reconfigure" default="false"/>       <!-- auto = start it when installed and a display is set -->
  <arg name="real_time_factor" default="1.0"/>
  <!-- sync: the simulator stops its clock after each frame until the controller answered it (needs /use_sim_time) -->
  <arg name="sync" default="false"/>
  <arg name="dashboard" default="false"/>             <!-- the browser dashboard on http://127.0.0.1:8080 -->
  <arg name="dashboard_host" default="127.0.0.1"/>    <!-- another address needs dashboard_token -->
  <arg name="dashboard_port" default="8080"/>
  <arg name="dashboard_token" default=""/>
  <arg name="foxglove" default="false"/>              <!-- a Foxglove WebSocket server on ws://127.0.0.1:8765 -->
  <arg name="foxglove_port" default="8765"/>

  <group ns="$(arg vehicle_namespace)">
    <!-- TF inside the namespace too, so two cars never share a frame tree -->
    <remap from="/tf" to="tf"/>
    <remap from="/tf_static" to="tf_static"/>
    <!-- The cfg defaults, overridden by one preset (sections named after the nodes; src/lane_following/presets.py).
         A node refuses to start on an unknown key or an out-of-range value in its section. -->
    <rosparam command="load" file="$(arg preset_file)"/>

    <group if="$(eval vehicle == 'sim')">
      <node pkg="lane_following" type="simulator" name="simulator" required="true">
        <param name="course" value="$(arg course)"/>
        <param name="lane" value="$(arg lane_)"/>
        <param name="conditions" value="$(arg condition)"/>
        <param name="real_time_factor" value="$(arg real_time_factor)"/>
        <param name="sync_to_controller" value="$(arg sync)"/>
      </node>
    </group>
    <group if="$(eval vehicle == 'dbw')">
      <node pkg="lane_following" type="camera" name="camera" required="true">
        <param name="source" value="$(arg camera_source)"/>
      </node>
    </group>

    <!-- required: a node that refuses to start (a bad preset value) or dies ends the whole launch, loudly. -->
    <node unless="$(arg fused)" pkg="lane_following" type="preprocessor" name="preprocessor" required="true"/>
    <node pkg="lane_following" type="$(eval 'lane_pipeline' if fused else 'lane_detector')" name="lane_detector"
          required="true">
      <param name="algorithm" value="$(arg lane_detector)"/>
    </node>
    <node pkg="lane_following" type="vehicle_controller" name="vehicle_controller" required="true">
      <param name="drive_on" value="$(arg drive_on)"/>
      <param name="speed" value="$(arg speed)"/>
      <param name="mode" value="$(arg mode)"/>
      <remap if="$(eval vehicle == 'dbw')" from="vehicle/steering_cmd" to="$(arg dbw_namespace)/steering_cmd"/>
      <remap if="$(eval vehicle == 'dbw')" from="vehicle/ulc_cmd" to="$(arg dbw_namespace)/ulc_cmd"/>
      <remap if="$(eval vehicle == 'dbw')" from="vehicle/enable" to="$(arg dbw_namespace)/enable"/>
      <remap if="$(eval vehicle == 'dbw')" from="vehicle/disable" to="$(arg dbw_namespace)/disable"/>
      <remap if="$(eval vehicle == 'dbw')" from="vehicle/dbw_enabled" to="$(arg dbw_namespace)/dbw_enabled"/>
      <remap if="$(eval vehicle == 'dbw')" from="vehicle/steering_report" to="$(arg dbw_namespace)/steering_report"/>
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
    <!-- After the preset: the launch argument wins over the preset's preprocessor_mode -->
    <param if="$(eval preprocessor != '')" name="preprocessor/preprocessor_mode" value="$(arg preprocessor)"/>

    <group if="$(arg measure_comfort)">
      <node pkg="lane_following" type="comfort_metrics" name="comfort_metrics" required="true">
        <remap from="gps/fix" to="$(arg gps_topic)"/>
        <remap from="imu/data" to="$(arg imu_topic)"/>
      </node>
      <!-- what `lanefollow comfort` reads: the node's scalars plus the raw fixes and IMU -->
      <node pkg="rosbag" type="record" name="comfort_recorder"
            args="-o $(arg bag_prefix) comfort/velocity comfort/acceleration comfort/yaw_rate $(arg gps_topic) $(arg imu_topic)"/>
    </group>
    <!-- Optional on the car: the Dataspeed driver and rqt_reconfigure, each only where it is installed -->
    <node if="$(eval str(dbw_driver).lower() != 'false')" pkg="lane_following" type="optional_launch" name="dbw_driver"
          args="--launch $(arg dbw_driver_launch) --mode $(arg dbw_driver)"/>
    <node if="$(eval str(rqt_reconfigure).lower() != 'false')" pkg="lane_following" type="optional_launch" name="rqt_reconfigure"
          args="--run rqt_reconfigure/rqt_reconfigure --mode $(arg rqt_reconfigure) --display"/>
  </group>
</launch>
