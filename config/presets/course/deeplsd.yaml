# Preset: deeplsd on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (lane_detector: cfg/DeepLsd.cfg,
# vehicle_controller: cfg/VehicleController.cfg; anything absent keeps its cfg default). Loaded by
# launch/lane_following.launch (lane_detector:=deeplsd) and `lanefollow trial/study/demo/detect --algorithm
# deeplsd` (setting "course"). Format: src/lane_following/presets.py.
# lane_detector: the course's tar seams, cracks and shadow edges are lines to DeepLSD too; the DeepLsd.cfg
# defaults of paint_contrast, paint_window_px and same_line_px are this course's tuning (keep only segments on
# paint, join the pieces of one line before taking the two lowest lines), so nothing is overridden here.
vehicle_controller:
  # With clean lane centres, 1.0 cuts every corner (mean |cte| 0.24 m outer, 0.28 m inner, max 0.54 m in the
  # 4 m corner); 0.4 under-steers into that corner; 0.5-0.55 keeps max |cte| near 0.3 m at 40-150 ms latency.
  sensitivity: 0.55
  # DeepLSD runs asynchronously at ~0.1 s a frame and re-publishes its latest estimate with its age.
  stale_timeout: 0.35
