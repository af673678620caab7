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
  # the car steers the arc through the centre-line point 1.5 s ahead (3.5-8 m; cfg defaults)
  steering_law: pure_pursuit
