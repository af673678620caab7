# Preset: dbscan on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (preprocessor: cfg/Preprocessor.cfg,
# lane_detector: cfg/Dbscan.cfg, vehicle_controller: cfg/VehicleController.cfg; anything absent keeps its cfg
# default). Loaded by launch/lane_following.launch (default for lane_detector:=dbscan) and by
# `lanefollow trial/study/demo/detect --algorithm dbscan` (setting "course"). Format: src/lane_following/presets.py.
lane_detector:
  hough_theta_deg: 1.0
  # 3x (all segments, below) joins consecutive centre-line dashes into one cluster.
  extension_factor: 3.0
  # long near dashes are extended too (100 px left two dashes of one line as "two lines" in curves).
  extension_max_length_px: 1000
  # bridges the 1.1-1.5 m dash gaps; still well below the lane width (>= 359 px at the ROI top).
  eps_px: 200.0
vehicle_controller:
  # with clean clusters 0.5-1.2 completes both lanes; 0.65 keeps mean |cte| low.
  sensitivity: 0.65
