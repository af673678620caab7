<launch>
  <!-- End-to-end latency of one lane detector (lanefollow bench-latency; node latency_probe, its docstring says how).
       phase loop: the closed loop of lane_following.launch (simulator camera at 30 Hz), stamp-based latency + CPU.
       phase step: preprocessor -> lane_detector -> vehicle_controller without the simulator; the probe publishes
                   image_raw itself and times a black-box step response.
       roslaunch lane_following latency.launch phase:=step lane_detector:=dbscan output:=/tmp/step.json -->
  <arg name="phase" default="step"/>                  <!-- loop | step -->
  <arg name="lane_detector" default="dbscan"/>
  <arg name="preset" default="$(find lane_following)/config/presets/course/$(arg lane_detector).yaml"/>
  <arg name="steps" default="10"/>
  <arg name="duration" default="10.0"/>               <!-- s, loop-phase window -->
  <arg name="rate" default="30.0"/>                   <!-- Hz, step-phase camera rate -->
  <arg name="output" default=""/>                     <!-- JSON result file; empty = only ~result -->
  <arg name="exit_when_done" default="true"/>         <!-- the probe is required: its end ends the launch -->
  <arg name="fused" default="false"/>                 <!-- preprocessor + detector in one process (lane_pipeline) -->

  <group if="$(eval phase == 'loop')">
    <include file="$(find lane_following)/launch/lane_following.launch">
      <arg name="vehicle" value="sim"/>
      <arg name="lane_detector" value="$(arg lane_detector)"/>
      <arg name="preset" value="$(arg preset)"/>
      <arg name="fused" value="$(arg fused)"/>
    </include>
  </group>

  <group if="$(eval phase == 'step')">
    <rosparam command="load" file="$(arg preset)"/>
    <node unless="$(arg fused)" pkg="lane_following" type="preprocessor" name="preprocessor"/>
    <node pkg="lane_following" type="$(eval 'lane_pipeline' if fused else 'lane_detector')" name="lane_detector">
      <param name="algorithm" value="$(arg lane_detector)"/>
    </node>
    <node pkg="lane_following" type="vehicle_controller" name="vehicle_controller">
      <param name="drive_on" value="true"/>
      <param name="mode" value="dbw"/>
      <param name="speed" value="1.0"/>
      <!-- Neutralise the designed steering ramp (not latency): the fastest rate and ratio 1 with a tiny angle
           limit make the first command after a new estimate cross zero (0.00035 rad at 17.5 rad/s: 20 us). -->
      <param name="steering_wheel_velocity_deg" value="1000.0"/>
      <param name="steering_ratio" value="1.0"/>
      <param name="max_road_wheel_angle_deg" value="0.01"/>
      <!-- A stall while the nodes start (the first frames through a cold detector on a loaded machine) is
           STALE; latched (the car's default) it would stop the controller for good and the probe never
           settles. A benchmark, not a car: faults clear when good input returns. -->
      <param name="fault_latch" value="false"/>
    </node>
  </group>

  <node pkg="lane_following" type="latency_probe" name="latency_probe" required="$(arg exit_when_done)"
        output="screen">
    <param name="mode" value="$(arg phase)"/>
    <param name="steps" value="$(arg steps)"/>
    <param name="duration" value="$(arg duration)"/>
    <param name="rate" value="$(arg rate)"/>
    <param name="output" value="$(arg output)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
    <rosparam if="$(eval phase == 'step' and not fused)" param="nodes">[preprocessor, lane_detector, vehicle_controller]</rosparam>
    <rosparam if="$(eval phase == 'step' and fused)" param="nodes">[lane_detector, vehicle_controller]</rosparam>
    <rosparam if="$(eval phase == 'loop' and not fused)" param="nodes">[simulator, preprocessor, lane_detector, vehicle_controller]</rosparam>
    <rosparam if="$(eval phase == 'loop' and fused)" param="nodes">[simulator, lane_detector, vehicle_controller]</rosparam>
  </node>
</launch>
