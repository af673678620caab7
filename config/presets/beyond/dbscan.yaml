# Preset: dbscan beyond the paper (issue 12): the course preset of dbscan (config/presets/course/dbscan.yaml: the ACTor
# camera on Lot H) with the lane tracker and pure-pursuit steering on the metric lane model. Overrides of the
# cfg defaults only; lane_detector.lane_model is cfg/LaneModel.cfg (served on /lane_detector/lane_model).
# `lanefollow trial -a dbscan --preset beyond`, `roslaunch lane_following lane_following.launch
# lane_detector:=dbscan preset:=$(rospack find lane_following)/config/presets/beyond/dbscan.yaml`.
lane_detector:
  lane_model:
    tracker: true
  hough_theta_deg: 1.0
  # 3x (all segments, below) joins consecutive centre-line dashes into one cluster.
  extension_factor: 3.0
  # long near dashes are extended too (100 px left two dashes of one line as "two lines" in curves).
  extension_max_length_px: 1000
  # bridges the 1.1-1.5 m dash gaps; still well below the lane width (>= 359 px at the ROI top).
  eps_px: 200.0
vehicle_controller:
  # the car steers the arc through the centre-line point 1.5 s ahead (3.5-8 m; cfg defaults)
  steering_law: pure_pursuit
