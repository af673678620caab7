# Preset: birdseye_track on the course (the ACTor camera on Lot H: 640x480, 2.0 m high, 36 deg pitch).
# Overrides of the cfg defaults only, in sections named after the nodes (lane_detector: cfg/BirdseyeTrack.cfg and
# its lane_model mapping, cfg/LaneModel.cfg, whose camera_geometry defaults are this camera; vehicle_controller:
# cfg/VehicleController.cfg). The paper's steering law, no tracker: `lanefollow trial -a birdseye_track
# --preset course`; with the tracker and pure pursuit: the "beyond" setting. Format: src/lane_following/presets.py.
vehicle_controller:
  # the paper's law on the centre at the ROI's middle row; 2 laps inner at 1.5 m/s, mean / max |cte|: 0.65 (DBSCAN's)
  # 0.227 / 0.627 m over 5 laps, 0.5 0.168 / 0.446 m, 0.4 0.118 / 0.322 m; 0.9 and 1.2 left the lane
  sensitivity: 0.4
