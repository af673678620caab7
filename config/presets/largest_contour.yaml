# Preset for the largest_contour detector on the ACTor course camera, loaded by launch/lane_following.launch (at the root
# namespace: sections are node names) and by `lanefollow trial/study/demo`. Keys are the names in the
# respective cfg (cfg/Preprocessor.cfg, cfg/LargestContour.cfg, cfg/VehicleController.cfg).
preprocessor:
  crop_top_frac: 0.45
  blur_enable: true
  blur_kernel: 5
  threshold_lower: 180
  threshold_upper: 255
lane_detector:
  dilate_iterations: 3
  dilate_kernel_px: 5
  # right completes the outer lane; the inner lane's right line leaves the view in its right corners (left completes the
  # inner lane but loses the outer lane's 7 m corner): no single side drives both lanes.
  follow_side: right
  search_half_only: true
  min_area_frac: 0.002
  offset_top_frac: 0.28
  offset_bottom_frac: 0.53
vehicle_controller:
  # 0.6-1.0 complete the outer lane; 0.7 halves the corner cutting of 1.0. The inner 4 m corner is out of reach for a single-line follower at 1.5 m/s.
  sensitivity: 0.7
  stale_timeout: 0.15
