# Preset: birdseye_track on highways, for forward dash cameras (the Udacity frames of ../shared/data/road_images:
# 960x540 and 1280x720, camera near the vehicle's centre line, vanishing point at ~59% of the height, hood below
# ~93%; lanes 3.7 m, dashed lines 3 m dash / 9 m gap, yellow left edge line).
# The detector works on the ground, so it needs the camera: no calibration comes with these frames, so the
# geometry below is estimated from them (1280x720 frames of udacity_advanced): a focal length of about 1150 px
# (a 60 deg wide dash camera), the horizon at 59 % of the height (the optical axis a little above it: pitch
# -3 deg), and the height that makes the lane 3.7 m wide at the bottom row of the ROI (1.2 m). Other frame sizes
# scale the intrinsics (the same camera saved smaller; the clips' cameras differ, so their distances are rougher).
# Overrides of the cfg defaults only, in sections named after the nodes (preprocessor: cfg/Preprocessor.cfg,
# lane_detector: cfg/BirdseyeTrack.cfg and its lane_model mapping, cfg/LaneModel.cfg). Every file of a setting
# stands alone (a launch file loads exactly one), so the preprocessor section is the same in each highway preset.
# Use: `lanefollow detect --algorithm birdseye_track --config highway ...`. Format: src/lane_following/presets.py.
preprocessor:
  crop_top_frac: 0.63     # just below the horizon: no cars or trees at the vanishing point
  crop_bottom_frac: 0.92  # above the hood of the 1280x720 camera
  # threshold_lower applies with threshold_mode: fixed only (the default is adaptive: local contrast, any light).
  # Fixed: yellow paint is ~185-200 in grey; sunlit concrete (test1, test5) ~170-200: 190 keeps the yellow edge.
  threshold_lower: 190
  mask_enable: true       # the road trapezoid only: drops the barriers, verges and neighbouring lanes
  mask_polygon: "0.0,1.0;0.42,0.0;0.58,0.0;1.0,1.0"
  # A dash 12 m ahead is a short stub in a dash camera's shallow view (length/width ~3): 5 drops it.
  adaptive_min_elongation: 3.0
lane_detector:
  lane_model:
    focal_px: 1150.0
    image_width: 1280
    image_height: 720
    camera_height_m: 1.2
    camera_pitch_deg: -3.0
  # the ROI sees the road from about 6 m to 40 m: the grid over 40 m, +-3 m across (3.7 m lanes)
  max_range_m: 40.0
  lateral_half_m: 3.0
  lane_width_m: 3.7
  width_tolerance_m: 0.8
  window_half_m: 0.5
  search_half_m: 0.6
  # a 3 m dash 9 m from the next is 3-10 % of the 6-40 m grid's rows: 5 % keeps one (12 % on the course camera)
  min_coverage: 0.05
