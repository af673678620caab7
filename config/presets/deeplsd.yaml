# Preset for the deeplsd detector on the ACTor course camera, loaded by launch/lane_following.launch (at the root
# namespace: sections are node names) and by `lanefollow trial/study/demo`. Keys are the names in the
# respective cfg (cfg/Preprocessor.cfg, cfg/DeepLsd.cfg, cfg/VehicleController.cfg).
preprocessor:
  crop_top_frac: 0.45
  blur_enable: true
  blur_kernel: 5
  threshold_lower: 180
  threshold_upper: 255
lane_detector:
  # The course's tar seams, cracks and shadow edges are lines to DeepLSD too: keep only segments on paint
  # (brighter than the road around them), and join the pieces of one line (dashes, a line broken by the cut
  # lines or the image border) before taking the two lowest lines.
  paint_contrast: 30.0
  paint_window_px: 31
  same_line_px: 80.0
vehicle_controller:
  # With clean lane centres, 1.0 cuts every corner (mean |cte| 0.24 m outer, 0.28 m inner, max 0.54 m in the
  # 4 m corner); 0.4 under-steers into that corner; 0.5-0.55 keeps max |cte| near 0.3 m at 40-150 ms latency.
  sensitivity: 0.55
  stale_timeout: 0.35
