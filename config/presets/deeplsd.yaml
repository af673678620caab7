# Preset for the deeplsd detector on the ACTor course camera, loaded by launch/lane_following.launch (at the root
# namespace: sections are node names) and by `lanefollow trial/study/demo`. Keys are the names in the
# respective cfg (cfg/Preprocessor.cfg, cfg/DeepLsd.cfg, cfg/VehicleController.cfg).
preprocessor:
  crop_top_frac: 0.45
  blur_enable: true
  blur_kernel: 5
  threshold_lower: 180
  threshold_upper: 255
lane_detector: {}
vehicle_controller:
  sensitivity: 1.0
  stale_timeout: 0.35
