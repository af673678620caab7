<launch>
  <!-- The original REU code's entry point, with its arguments: one car, everything under its namespace.
       roslaunch lane_following follow_lane_one_car.launch                                   # robot1, simulator
       roslaunch lane_following follow_lane_one_car.launch vehicle_namespace:=actor2 vehicle:=dbw lane_name:=northbound
       roslaunch lane_following follow_lane_one_car.launch lane_detector:=lsrl preset:=course measure_comfort:=true
       Every node and topic (the DBW's vehicle/*, image_raw, lane/*, cmd_vel, tf, the comfort topics) lies
       under /$(arg vehicle_namespace); /rosout is the master's. -->
  <arg name="vehicle_namespace" default="robot1"/>  <!-- robot1 in simulation, actor1 / actor2 on the cars -->
  <arg name="lane_detector" default="dbscan"/>      <!-- largest_contour | lsrl | kmeans | dbscan | deeplsd -->
  <!-- preprocessor:=generic | easy_birdseye | crop_only | passthrough; empty = the preset's preprocessor_mode -->
  <arg name="preprocessor" default=""/>
  <!-- lane_name: the original's names (northbound = inner, clockwise; eastbound = outer, counter-clockwise)
       or ours (inner | outer) -->
  <arg name="lane_name" default="eastbound"/>
  <arg name="measure_comfort" default="false"/>     <!-- comfort_metrics node + a rosbag of its topics -->
  <arg name="vehicle" default="sim"/>               <!-- sim | dbw -->
  <!-- preset: a setting (reu = the original's values, course = ours on Lot H) or a YAML file -->
  <arg name="preset" default="reu"/>
  <arg name="mode" default="dbw"/>                  <!-- dbw (SteeringCmd + UlcCmd) | twist (cmd_vel) -->
  <arg name="camera_source" default="/dev/video0"/>
  <arg name="course" default="lot_h_replica"/>
  <arg name="condition" default=""/>
  <arg name="bag_prefix" default="$(env HOME)/lane_follow_comfort"/>  <!-- rosbag record -o prefix -->
  <arg name="gps_topic" default="vehicle/gps/fix"/>    <!-- NavSatFix (the Piksi's fix on the car) -->
  <arg name="imu_topic" default="vehicle/imu/data_raw"/>  <!-- sensor_msgs/Imu -->
  <arg name="dbw_driver_launch" default=""/>        <!-- e.g. $(find dbw_polaris_can)/launch/dbw.launch; empty = none -->
  <arg name="rqt_reconfigure" default="false"/>     <!-- start rqt_reconfigure (needs a display) -->

  <arg name="lane" value="$(eval {'northbound': 'inner', 'eastbound': 'outer'}.get(lane_name, lane_name))"/>
  <arg name="preset_file" value="$(eval preset if preset.endswith(('.yaml', '.yml')) else
       find('lane_following') + '/config/presets/' + preset + '/' + lane_detector + '.yaml')"/>

  <group ns="$(arg vehicle_namespace)">
    <!-- TF inside the namespace too, so two cars never share a frame tree -->
    <remap from="/tf" to="tf"/>
    <remap from="/tf_static" to="tf_static"/>
    <include file="$(find lane_following)/launch/lane_following.launch">
      <arg name="vehicle" value="$(arg vehicle)"/>
      <arg name="lane_detector" value="$(arg lane_detector)"/>
      <arg name="lane" value="$(arg lane)"/>
      <arg name="course" value="$(arg course)"/>
      <arg name="condition" value="$(arg condition)"/>
      <arg name="mode" value="$(arg mode)"/>
      <arg name="vehicle_namespace" value="vehicle"/>  <!-- relative: the DBW topics under this car -->
      <arg name="camera_source" value="$(arg camera_source)"/>
      <arg name="preset" value="$(arg preset_file)"/>
    </include>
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
    <include if="$(eval dbw_driver_launch != '')" file="$(arg dbw_driver_launch)"/>
    <node if="$(arg rqt_reconfigure)" pkg="rqt_reconfigure" type="rqt_reconfigure" name="rqt_reconfigure"/>
  </group>
</launch>
