# Preset: lsrl on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (lane_detector: cfg/Lsrl.cfg,
# vehicle_controller: cfg/VehicleController.cfg; anything absent keeps its cfg default; the Lsrl.cfg defaults
# are this camera's). Loaded by launch/lane_following.launch (lane_detector:=lsrl) and `lanefollow
# trial/study/demo/detect --algorithm lsrl` (setting "course"). Format: src/lane_following/presets.py.
vehicle_controller:
  # 1.0 cut the inner 4 m corner off the lane (cte -0.73 m); 0.4 under-steers there; 0.65 sits mid-window.
  sensitivity: 0.65
