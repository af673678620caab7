# Preset for the dbscan detector on the ACTor course camera, loaded by launch/lane_following.launch (at the root
# namespace: sections are node names) and by `lanefollow trial/study/demo`. Keys are the names in the
# respective cfg (cfg/Preprocessor.cfg, cfg/Dbscan.cfg, cfg/VehicleController.cfg).
preprocessor:
  crop_top_frac: 0.45
  blur_enable: true
  blur_kernel: 5
  threshold_lower: 180
  threshold_upper: 255
lane_detector:
  canny_enable: true
  canny_low: 50
  canny_high: 150
  hough_rho_px: 1.0
  hough_theta_deg: 1.0
  hough_threshold: 20
  min_line_length_px: 10
  max_line_gap_px: 10
  min_abs_slope: 0.5
  # 3x (all segments, below) joins consecutive centre-line dashes into one cluster.
  extension_factor: 3.0
  # long near dashes are extended too (100 px left two dashes of one line as "two lines" in curves).
  extension_max_length_px: 1000
  line_thickness_px: 2
  percent_downsample: 10.0
  max_points: 200
  # bridges the 1.1-1.5 m dash gaps; still well below the lane width (>= 359 px at the ROI top).
  eps_px: 200.0
  min_samples: 3
  min_cluster_points: 10
  centre_mode: common_row
  offset_top_frac: 0.28
  offset_bottom_frac: 0.53
vehicle_controller:
  # with clean clusters 0.5-1.2 completes both lanes; 0.65 keeps mean |cte| low.
  sensitivity: 0.65
  stale_timeout: 0.15
