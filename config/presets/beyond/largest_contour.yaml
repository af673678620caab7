# Preset: largest_contour beyond the paper (issue 12): the course preset of largest_contour (config/presets/course/largest_contour.yaml: the ACTor
# camera on Lot H) with the lane tracker and pure-pursuit steering on the metric lane model. Overrides of the
# cfg defaults only; lane_detector.lane_model is cfg/LaneModel.cfg (served on /lane_detector/lane_model).
# `lanefollow trial -a largest_contour --preset beyond`, `roslaunch lane_following lane_following.launch
# lane_detector:=largest_contour preset:=$(rospack find lane_following)/config/presets/beyond/largest_contour.yaml`.
lane_detector:
  lane_model:
    tracker: true
  # right completes the outer lane; the inner lane's right line leaves the view in its right corners (left
  # completes the inner lane but loses the outer lane's 7 m corner): no single side drives both lanes.
  follow_side: right  # pin: equals the cfg default; pinned so a change of the default does not change this preset
vehicle_controller:
  # the car steers the arc through the centre-line point 1.5 s ahead (3.5-8 m; cfg defaults)
  steering_law: pure_pursuit
