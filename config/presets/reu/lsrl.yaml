# Preset: lsrl as the original REU code ran it (setting "reu": the original's default values, each commented
# with its original name; the course camera, 640x480). `lanefollow trial --preset reu`,
# `roslaunch lane_following follow_lane_one_car.launch lane_detector:=lsrl` (preset:=reu).
# The original bird-eye node ran behind preprocessor:=passthrough and cropped (0.5) and thresholded (200)
# itself; here the one Preprocessor does those two steps (generic, blur off), the detector the rest.
# pers 0.17 / pers_width 0.5: the original warped the whole crop onto a trapezoid (bottom edge from 0.17 to
# 0.33 of the width, output 0.5 wide); as a source quad onto our rectangle that is the top edge of the crop
# and a bottom edge 1.54 widths each side of the centre (the inverse of that warp at 640 px).
preprocessor:
  crop_top_frac: 0.5  # the bird-eye node's own crop 0.5
  blur_enable: false  # passthrough: no blur
  threshold_mode: fixed  # the bird-eye node's own global threshold
  threshold_lower: 200  # threshold 200
lane_detector:
  src_top_half_width_frac: 0.5  # pers 0.17: the crop's full top edge
  src_bottom_half_width_frac: 1.54  # pers 0.17: the bottom edge squeezed to 0.17..0.33 of the width
  warp_width_frac: 0.5  # pin: pers_width 0.5
  hough_rho_px: 3.0  # Hough rho 3
  hough_threshold: 20  # Hough threshold 20
  min_abs_slope: 1.5  # pin: |slope| >= 1.5
  extension_factor: 1.5  # segments extended 1.5x
  min_side_points: 10  # pin: >= 10 points per side
  angle_law: reu  # its own angle law: degrees / 2 * 8 / 180, clamped to +-1
  dead_band: 0.15  # pin: dead-band 0.15
  crop_lines_hor: 0.5  # crop_lines_hor 0.5: the centred half of the bird-eye width is fitted
  crop_lines_ver: 0.5  # crop_lines_ver 0.5: its lower half
  triangle_mask: true  # the triangular dynamic mask
  lookahead_frac: 0.75  # the centre at half the height of the crop_lines window (cy = r // 2)
vehicle_controller:
  speed: 1.0  # pin: speed 1.0 (0-5)
  sensitivity: 1.0  # pin: twist_multiplier 1.0 of the DBW law (the course preset uses 0.65)
  twist_law: reu  # angular.z = -atan2(x, y) * twist_multiplier in twist mode
  twist_multiplier: 1.0  # pin: twist_multiplier 1.0 (0-2)
  accel_limit: 0.0  # UlcCmd linear_accel 0 = the ULC's default
  decel_limit: 0.0  # UlcCmd linear_decel 0 = the ULC's default
