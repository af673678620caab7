# Preset: dbscan as the original REU code ran it (setting "reu": the original's default values, each commented
# with its original name; the course camera, 640x480). `lanefollow trial --preset reu`,
# `roslaunch lane_following follow_lane_one_car.launch lane_detector:=dbscan` (preset:=reu).
# The generic preprocessor's polygon mask and perspective warp were off in the original node (use_poly_mask /
# use_warp_perspective false; their corner values the whole image and the identity), as here; its easy_birdseye
# squeeze factors (top 0.2, bottom 0.8 of the half width) are set for preprocessor:=easy_birdseye. Values are
# the nodes' initial ones: their .cfg defaults, which the reconfigure server applies at start, were not read.
preprocessor:
  preprocessor_mode: generic  # pin: preprocessor:=generic
  crop_top_frac: 0.55  # crop top 55 % (the launch yamls)
  blur_kernel: 5  # pin: median blur 5
  grayscale_enable: true  # pin: grayscale
  threshold_mode: fixed  # the original's global white threshold
  threshold_lower: 220  # white threshold >= 220
  canny_enable: true  # Canny on (in the preprocessor: the detector runs Hough on its edges)
  mask_enable: false  # pin: use_poly_mask false
  warp_enable: false  # pin: use_warp_perspective false
  squeeze_factor_top: 0.1  # easy_birdseye squeeze_factor_top 0.2 (of the half width; ours: of the width)
  squeeze_factor_bottom: 0.4  # easy_birdseye squeeze_factor_bottom 0.8 (of the half width)
lane_detector:
  canny_enable: false  # Hough on the preprocessed (Canny) image itself
  hough_thin: false  # the original's Hough input (not the run centres of this package's default)
  point_source: raster  # the original's points: the segments drawn, a share of their pixels
  min_segment_length_px: 0  # no length limit beyond min_line_length_px
  hough_threshold: 20  # pin: Hough threshold 20
  min_line_length_px: 10  # pin: min length 10
  max_line_gap_px: 10  # pin: max gap 10
  hough_rho_px: 3.0  # rho 3
  min_abs_slope: 0.5  # pin: slope 0.5 (the launch yaml; the node's own default was 2.5)
  extension_max_length_px: 100  # pin: segments shorter than 100 px extended
  percent_downsample: 10.0  # pin: 1-10 % point downsampling (its upper end)
  eps_px: 70.0  # eps 70
  min_samples: 3  # pin: min_samples 3
  min_cluster_points: 10  # pin: clusters >= 10 points
  centre_mode: centroid  # the mean of the two cluster centroids
vehicle_controller:
  speed: 1.0  # pin: speed 1.0 (0-5)
  sensitivity: 1.0  # pin: twist_multiplier 1.0 of the DBW law (the course preset uses 0.65)
  twist_law: reu  # angular.z = -atan2(x, y) * twist_multiplier in twist mode
  twist_multiplier: 1.0  # pin: twist_multiplier 1.0 (0-2)
  accel_limit: 0.0  # UlcCmd linear_accel 0 = the ULC's default
  decel_limit: 0.0  # UlcCmd linear_decel 0 = the ULC's default
