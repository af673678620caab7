# Preset: birdseye_track beyond the paper (issue 12): the course preset of birdseye_track
# (config/presets/course/birdseye_track.yaml: the ACTor camera on Lot H) with the lane tracker and pure-pursuit
# steering on the metric lane model. Overrides of the cfg defaults only; lane_detector.lane_model is
# cfg/LaneModel.cfg (served on /lane_detector/lane_model; its camera_geometry is also the detector's camera).
# `lanefollow trial -a birdseye_track --preset beyond`, `roslaunch lane_following lane_following.launch
# lane_detector:=birdseye_track preset:=$(rospack find lane_following)/config/presets/beyond/birdseye_track.yaml`.
lane_detector:
  lane_model:
    tracker: true
vehicle_controller:
  # the car steers the arc through the centre-line point 1.5 s ahead (2.5-8 m)
  steering_law: pure_pursuit
  # the course ROI sees the ground 2.5-4.6 m ahead of the rear axle: from 2.5 m the look-ahead point lies in the
  # seen stretch at the paper's speeds (3.5 m, the cfg default, on the inner lane at 1.5 m/s: 2 laps with mean |cte|
  # 0.082 m, max 0.311 m; 2.5 m: 0.041 m, 0.171 m)
  lookahead_min_m: 2.5
