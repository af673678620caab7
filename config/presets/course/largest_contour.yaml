# Preset: largest_contour on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (lane_detector: cfg/LargestContour.cfg,
# vehicle_controller: cfg/VehicleController.cfg; anything absent keeps its cfg default). Loaded by
# launch/lane_following.launch (lane_detector:=largest_contour) and `lanefollow trial/study/demo/detect
# --algorithm largest_contour` (setting "course"). Format: src/lane_following/presets.py.
lane_detector:
  # right completes the outer lane; the inner lane's right line leaves the view in its right corners (left
  # completes the inner lane but loses the outer lane's 7 m corner): no single side drives both lanes.
  follow_side: right  # pin: equals the cfg default; pinned so a change of the default does not change this preset
vehicle_controller:
  # 0.6-1.0 complete the outer lane; 0.7 halves the corner cutting of 1.0. The inner 4 m corner is out of reach
  # for a single-line follower at 1.5 m/s.
  sensitivity: 0.7
