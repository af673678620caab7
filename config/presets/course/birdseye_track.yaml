# Preset: birdseye_track on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (lane_detector: cfg/BirdseyeTrack.cfg and
# its lane_model mapping, cfg/LaneModel.cfg, whose camera_geometry defaults are this camera; vehicle_controller:
# cfg/VehicleController.cfg). The paper's steering law, no tracker: `lanefollow trial -a birdseye_track
# --preset course`; with the tracker and pure pursuit: the "beyond" setting. Format: src/lane_following/presets.py.
vehicle_controller:
  # the centre is reported at the ROI's middle row, as DBSCAN's (0.65 there)
  sensitivity: 0.65
