# Preset: kmeans on highways, for forward dash cameras (the Udacity frames of ../shared/data/road_images:
# 960x540 and 1280x720, camera near the vehicle's centre line, vanishing point at ~59% of the height, hood
# below ~93%; lanes 3.7 m, dashed lines 3 m dash / 9 m gap, yellow left edge line). Geometry is in fractions,
# so both sizes share it. Measured on straight_lines1/2, solidWhiteRight, solidYellowLeft (ROI fractions of
# width): left line x = 0.455 (top row) .. 0.225 (bottom row), right line x = 0.548 .. 0.80, lane centre
# 0.50 .. 0.51.
# Overrides of the cfg defaults (which are the course camera's) only, in sections named after the nodes
# (preprocessor: cfg/Preprocessor.cfg, lane_detector: cfg/KMeans.cfg). Every file of a setting stands alone (a
# launch file loads exactly one), so the preprocessor section is the same in each highway preset.
# Use: `lanefollow detect --algorithm kmeans --config highway ...`. Format: src/lane_following/presets.py.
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
  # Highway dashes are 3 m long with 9 m gaps: a tall band (60% of the ROI) still meets a dash on most frames,
  # and each line's x is its fitted line's at the search row (its mean x would move with the dashes).
  band_half_frac: 0.3
  row_fit: true
  column_min_frac: 0.0
  min_run_px: 4
  lane_width_frac: 0.38
  # The vanishing point at ~59 % of the frame height lies 0.04 / 0.29 of the ROI's height above it: lane widths
  # on the alternate bands (alt_bands) scale with the distance to that row.
  horizon_row_frac: -0.14
