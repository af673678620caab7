# Preset: kmeans on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (lane_detector: cfg/KMeans.cfg,
# vehicle_controller: cfg/VehicleController.cfg; anything absent keeps its cfg default; the KMeans.cfg defaults
# are this camera's). Loaded by launch/lane_following.launch (lane_detector:=kmeans) and `lanefollow
# trial/study/demo/detect --algorithm kmeans` (setting "course"). Format: src/lane_following/presets.py.
vehicle_controller:
  # 1.0 cut every corner (mean |cte| 0.22-0.26 m); 0.5 under-steers into the 4 m corner; 0.7 completes both lanes.
  sensitivity: 0.7
