# Preset: deeplsd as the original REU code ran it (setting "reu": the original's default values, each commented
# with its original name; the course camera, 640x480; DeepLSD reads the grey ROI, so of the preprocessor only
# the crop applies). `lanefollow trial --preset reu`,
# `roslaunch lane_following follow_lane_one_car.launch lane_detector:=deeplsd` (preset:=reu).
# The original's extension 2 lengthened each end of a segment by 2 times its length (5 times as long in all):
# extension_mode per_end. With one line seen it aimed at the image centre +- 100 px on the side away from the
# line, at the middle row, wherever the line was: one_line_target image_centre.
preprocessor:
  crop_top_frac: 0.55  # crop top 55 % (the launch yamls)
lane_detector:
  paint_mask_threshold: 170  # threshold 170: the network sees the mask of pixels brighter than 170
  paint_mask_dilate_px: 5  # pin: the dilated mask (5x5 dilation)
  paint_contrast: 0.0  # off: ours (the original's paint test is the input mask above)
  cut_spacing_px: 22  # 10 horizontal cut lines over the 216-row ROI
  min_abs_slope: 0.3  # pin: slope > 0.3
  min_length_px: 10.0  # length > 10
  extension_factor: 2.0  # extension 2
  extension_mode: per_end  # extend(): each end by factor x the segment (x1 - factor dx, x2 + factor dx)
  eps_px: 100.0  # DBSCAN eps 100
  min_samples: 2  # DBSCAN min 2
  offset_top_frac: 0.15625  # +-100 px one-line offset at 640 px width
  offset_bottom_frac: 0.15625  # +-100 px one-line offset
  one_line_target: image_centre  # one line: desired x = cols // 2 +- 100 away from the line, y = rows // 2
  inference_rate_hz: 5.0  # 5 Hz inference
  publish_rate_hz: 60.0  # 60 Hz republish
vehicle_controller:
  speed: 1.0  # pin: speed 1.0 (0-5)
  sensitivity: 1.0  # pin: twist_multiplier 1.0 of the DBW law
  twist_law: reu  # angular.z = -atan2(x, y) * twist_multiplier in twist mode
  twist_multiplier: 1.0  # pin: twist_multiplier 1.0 (0-2)
  accel_limit: 0.0  # UlcCmd linear_accel 0 = the ULC's default
  decel_limit: 0.0  # UlcCmd linear_decel 0 = the ULC's default
  stale_timeout: 0.5  # none in the original: at 5 Hz inference an estimate is up to 0.2 s + inference old
