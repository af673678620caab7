<launch>
  <!-- The original REU code's entry point, with its arguments and defaults: one car, everything under its
       namespace (lane_following.launch with the original's defaults).
       roslaunch lane_following follow_lane_one_car.launch                                   # robot1, simulator
       roslaunch lane_following follow_lane_one_car.launch vehicle_namespace:=actor2 vehicle:=dbw lane_name:=northbound
       roslaunch lane_following follow_lane_one_car.launch lane_detector:=lsrl preset:=course measure_comfort:=true
       Every node and topic (the DBW's vehicle/*, image_raw, lane/*, cmd_vel, tf, the comfort topics) lies
       under /$(arg vehicle_namespace); /rosout is the master's. -->
  <arg name="vehicle_namespace" default="robot1"/>  <!-- robot1 in simulation, actor1 / actor2 on the cars -->
  <arg name="lane_detector" default="dbscan"/>      <!-- largest_contour | lsrl | kmeans | dbscan | deeplsd | birdseye_track -->
  <!-- preprocessor:=generic | easy_birdseye | crop_only | passthrough; empty = the preset's preprocessor_mode -->
  <arg name="preprocessor" default=""/>
  <!-- lane_name: the original's names (northbound = inner, clockwise; eastbound = outer, counter-clockwise)
       or ours (inner | outer) -->
  <arg name="lane_name" default="eastbound"/>
  <arg name="measure_comfort" default="false"/>     <!-- comfort_metrics node + a rosbag of its topics -->
  <arg name="vehicle" default="sim"/>               <!-- sim | dbw -->
  <!-- preset: a setting (reu = the original's values, course = ours on Lot H) or a YAML file; birdseye_track has
       no reu preset (the original had no such detector): give it preset:=course or beyond -->
  <arg name="preset" default="reu"/>
  <arg name="mode" default="dbw"/>                  <!-- dbw (SteeringCmd + UlcCmd) | twist (cmd_vel) -->
  <arg name="camera_source" default="/dev/video0"/>
  <arg name="course" default="lot_h_replica"/>
  <arg name="condition" default=""/>
  <arg name="bag_prefix" default="$(env HOME)/lane_follow_comfort"/>  <!-- rosbag record -o prefix -->
  <arg name="gps_topic" default="vehicle/gps/fix"/>    <!-- NavSatFix (the Piksi's fix on the car) -->
  <arg name="imu_topic" default="vehicle/imu/data_raw"/>  <!-- sensor_msgs/Imu -->
  <!-- the Dataspeed driver on the car and rqt_reconfigure, as the original: each only where it is installed
       (auto), or required (true), or not at all (false) -->
  <arg name="dbw_driver" default="$(eval 'auto' if vehicle == 'dbw' else 'false')"/>
  <arg name="dbw_driver_launch" default="dbw_polaris_can/launch/dbw.launch"/>  <!-- PACKAGE/path or absolute -->
  <arg name="rqt_reconfigure" default="auto"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="sync" default="false"/>                <!-- the simulator waits for the controller (/use_sim_time) -->

  <include file="$(find lane_following)/launch/lane_following.launch" pass_all_args="true"/>
</launch>
