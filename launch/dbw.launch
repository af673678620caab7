<launch>
  <!-- A real Dataspeed DBW vehicle (ACTor): camera -> preprocessor -> lane_detector -> vehicle_controller,
       commands on [vehicle_namespace/]vehicle/{steering_cmd, ulc_cmd, enable, disable}; the Dataspeed driver and
       rqt_reconfigure are started where installed (dbw_driver:=auto, rqt_reconfigure:=auto), as the original did.
       The original REU arguments: vehicle_namespace (actor1 / actor2; / = none), preprocessor, lane_detector,
       lane_name (northbound / eastbound or inner / outer), measure_comfort.
       Arm with: rosrun dynamic_reconfigure dynparam set /vehicle_controller drive_on true
       (under a namespace: /actor1/vehicle_controller) -->
  <arg name="vehicle_namespace" default="/"/>
  <arg name="lane_detector" default="dbscan"/>
  <arg name="lane" default="outer"/>
  <arg name="lane_name" default=""/>
  <arg name="preprocessor" default=""/>
  <arg name="measure_comfort" default="false"/>
  <arg name="bag_prefix" default="$(env HOME)/lane_follow_comfort"/>
  <arg name="gps_topic" default="vehicle/gps/fix"/>
  <arg name="imu_topic" default="vehicle/imu/data_raw"/>
  <arg name="dbw_namespace" default="vehicle"/>
  <arg name="dbw_driver" default="auto"/>
  <arg name="dbw_driver_launch" default="dbw_polaris_can/launch/dbw.launch"/>
  <arg name="rqt_reconfigure" default="auto"/>
  <arg name="camera_source" default="/dev/video0"/>
  <arg name="mode" default="dbw"/>
  <arg name="preset" default="course"/>
  <include file="$(find lane_following)/launch/lane_following.launch" pass_all_args="true">
    <arg name="vehicle" value="dbw"/>
    <arg name="drive_on" value="false"/>
  </include>
</launch>
