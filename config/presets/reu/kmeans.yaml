# Preset: kmeans as the original REU code ran it (setting "reu": the original's default values, each commented
# with its original name; the course camera, 640x480). `lanefollow trial --preset reu`,
# `roslaunch lane_following follow_lane_one_car.launch lane_detector:=kmeans` (preset:=reu).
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
  canny_enable: true  # Canny on
  mask_enable: false  # pin: use_poly_mask false
  warp_enable: false  # pin: use_warp_perspective false
  squeeze_factor_top: 0.1  # easy_birdseye squeeze_factor_top 0.2 (of the half width; ours: of the width)
  squeeze_factor_bottom: 0.4  # easy_birdseye squeeze_factor_bottom 0.8 (of the half width)
lane_detector:
  search_row_frac: 0.5  # pin: the middle row
  band_half_frac: 0.0  # the middle row alone
  min_lane_gap_frac: 0.15625  # minimum_lane_gap 100 px at 640 px width
  # The original clustered every white pixel of the row: none of our run filters (on Canny edges, which are
  # 1-2 px wide, min_run_px 8 would drop every line).
  min_run_px: 1  # no run filter
  max_run_frac: 1.0  # no run filter
  max_white_frac: 1.0  # no saturation filter
  alt_bands: 0  # the original searched its one row only
  min_abs_slope: 0.0  # the original kept white of any orientation
  width_min_ratio: 0.0  # two centroids minimum_lane_gap apart were two lines, however far apart
  width_max_ratio: 10.0  # no upper limit either
vehicle_controller:
  speed: 1.0  # pin: speed 1.0 (0-5)
  sensitivity: 1.0  # pin: twist_multiplier 1.0 of the DBW law (the course preset uses 0.65)
  twist_law: reu  # angular.z = -atan2(x, y) * twist_multiplier in twist mode
  twist_multiplier: 1.0  # pin: twist_multiplier 1.0 (0-2)
  accel_limit: 0.0  # UlcCmd linear_accel 0 = the ULC's default
  decel_limit: 0.0  # UlcCmd linear_decel 0 = the ULC's default
