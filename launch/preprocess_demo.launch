<launch>
  <!-- Quick-start pipeline demo: recorded frames (made by our own code) -> camera -> preprocessor ->
       frame_recorder, which writes the preprocessed frames + summary.json to out_dir and ends the launch. -->
  <arg name="source" default="$(find lane_following)/test/data/synthetic_frames.bag"/>
  <arg name="out_dir" default="$(env PWD)/out/preprocess_demo"/>
  <arg name="rate_hz" default="30.0"/>

  <node pkg="lane_following" type="camera" name="camera">
    <param name="source" value="$(arg source)"/>
    <param name="loop" value="false"/>
    <param name="rate_hz" value="$(arg rate_hz)"/>
  </node>
  <node pkg="lane_following" type="preprocessor" name="preprocessor"/>
  <node pkg="lane_following" type="frame_recorder" name="frame_recorder" required="true" output="screen">
    <param name="out_dir" value="$(arg out_dir)"/>
    <param name="idle_timeout" value="2.0"/>
  </node>
</launch>
