# Preset: dbscan on highways, for forward dash cameras (the Udacity frames of ../shared/data/road_images:
# 960x540 and 1280x720, camera near the vehicle's centre line, vanishing point at ~59% of the height, hood
# below ~93%; lanes 3.7 m, dashed lines 3 m dash / 9 m gap, yellow left edge line). Geometry is in fractions,
# so both sizes share it. Measured on straight_lines1/2, solidWhiteRight, solidYellowLeft (ROI fractions of
# width): left line x = 0.455 (top row) .. 0.225 (bottom row), right line x = 0.548 .. 0.80, lane centre
# 0.50 .. 0.51.
# Overrides of the cfg defaults (which are the course camera's) only, in sections named after the nodes
# (preprocessor: cfg/Preprocessor.cfg, lane_detector: cfg/Dbscan.cfg). Every file of a setting stands alone (a
# launch file loads exactly one), so the preprocessor section is the same in each highway preset.
# Use: `lanefollow detect --algorithm dbscan --config highway ...`. Format: src/lane_following/presets.py.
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
  # Canny edges, not the run centres (the cfg default): on the 763 real frames of `lanefollow road-check` the run
  # centres gave 95.0 % TWO_LINES but 33 instead of 24 centre outliers in 740 clip frames (far dashes of a few
  # pixels carry more Hough votes on two edges). Speed matters less here than on the course camera.
  hough_thin: false
  # Far dashes are 10-30 px long on 480-720 px high frames: fewer votes, shorter segments, smaller clusters.
  hough_threshold: 10
  min_line_length_px: 8
  # ... so no extra length limit: min_line_length_px alone decides.
  min_segment_length_px: 0
  # a 10-30 px dash sampled every 6 px gives 2-5 points, at or under min_cluster_points (5); 3 px keeps them.
  sample_step_px: 3.0
  max_line_gap_px: 20
  percent_downsample: 20.0
  eps_px: 30.0
  min_cluster_points: 5
  # The ego lane's lines are the innermost on each side: a barrier's foot or a concrete patch further out
  # reaches lower in the image than a dashed line between two dashes.
  line_pair: innermost
  offset_top_frac: 0.046
  offset_bottom_frac: 0.29
