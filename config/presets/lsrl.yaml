# Preset for the lsrl detector on the ACTor course camera, loaded by launch/lane_following.launch (at the root
# namespace: sections are node names) and by `lanefollow trial/study/demo`. Keys are the names in the
# respective cfg (cfg/Preprocessor.cfg, cfg/Lsrl.cfg, cfg/VehicleController.cfg).
preprocessor:
  crop_top_frac: 0.45
  blur_enable: true
  blur_kernel: 5
  threshold_lower: 180
  threshold_upper: 255
lane_detector:
  src_top_y_frac: 0.0
  src_bottom_y_frac: 1.0
  src_top_center_x_frac: 0.5
  src_top_half_width_frac: 0.422
  src_bottom_center_x_frac: 0.5
  src_bottom_half_width_frac: 0.796
  warp_width_frac: 0.5
  warp_height_frac: 1.0
  canny_low: 50
  canny_high: 150
  hough_rho_px: 1.0
  hough_theta_deg: 1.0
  hough_threshold: 15
  min_line_length_px: 10
  max_line_gap_px: 10
  min_abs_slope: 1.5
  min_side_points: 10
  lookahead_frac: 0.5
  dynamic_midpoint: true
  fallback: lane_width
  lane_width_frac: 0.667
vehicle_controller:
  # 1.0 cut the inner 4 m corner off the lane (cte -0.73 m); 0.4 under-steers there; 0.65 sits mid-window.
  sensitivity: 0.65
  stale_timeout: 0.15
