# Preset: largest_contour as the original REU code ran it (setting "reu": the original's default values,
# each commented with its original name; the course camera, 640x480). `lanefollow trial --preset reu`,
# `roslaunch lane_following follow_lane_one_car.launch lane_detector:=largest_contour` (preset:=reu).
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
  dilate_kernel_px: 5  # pin: dilate kernel 5x5
  dilate_iterations: 3  # pin: dilate 3 times
  follow_side: right  # pin: right line
  search_half_only: true  # pin: right half of the image
  offset_top_frac: 0.28125  # from_right_offset 180 px at 640 px width, constant over the rows
  offset_bottom_frac: 0.28125  # from_right_offset 180 px at 640 px width
  other_side_fallback: false  # the original reported no line when its half had none
vehicle_controller:
  speed: 1.0  # pin: speed 1.0 (0-5)
  sensitivity: 1.0  # pin: twist_multiplier 1.0 of the DBW law (the course preset uses 0.7)
  twist_law: reu  # angular.z = -atan2(x, y) * twist_multiplier in twist mode
  twist_multiplier: 1.0  # pin: twist_multiplier 1.0 (0-2)
  accel_limit: 0.0  # UlcCmd linear_accel 0 = the ULC's default
  decel_limit: 0.0  # UlcCmd linear_decel 0 = the ULC's default
