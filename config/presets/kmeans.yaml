# Preset for the kmeans detector on the ACTor course camera, loaded by launch/lane_following.launch (at the root
# namespace: sections are node names) and by `lanefollow trial/study/demo`. Keys are the names in the
# respective cfg (cfg/Preprocessor.cfg, cfg/KMeans.cfg, cfg/VehicleController.cfg).
preprocessor:
  crop_top_frac: 0.45
  blur_enable: true
  blur_kernel: 5
  threshold_lower: 180
  threshold_upper: 255
lane_detector:
  search_row_frac: 0.5
  band_half_frac: 0.008
  column_min_frac: 0.5
  min_run_px: 8
  max_run_frac: 0.1
  max_white_frac: 0.5
  max_points: 256
  min_lane_gap_frac: 0.15
  lane_width_frac: 0.81
  warm_start: true
  max_held_frames: 30
vehicle_controller:
  # 1.0 cut every corner (mean |cte| 0.22-0.26 m); 0.5 under-steers into the 4 m corner; 0.7 completes both lanes.
  sensitivity: 0.7
  stale_timeout: 0.15
