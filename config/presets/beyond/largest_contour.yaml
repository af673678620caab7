# Preset: largest_contour beyond the paper (issue 12): the course preset of largest_contour (config/presets/course/largest_contour.yaml: the ACTor
# camera on Lot H) with the lane tracker and pure-pursuit steering on the metric lane model. Overrides of the
# cfg defaults only; lane_detector.lane_model is cfg/LaneModel.cfg (served on /lane_detector/lane_model).
# `lanefollow trial -a largest_contour --preset beyond`, `roslaunch lane_following lane_following.launch
# lane_detector:=largest_contour preset:=$(rospack find lane_following)/config/presets/beyond/largest_contour.yaml`.
lane_detector:
  lane_model:
    tracker: true
    # the painted lane is 3.0 m wide: a tight width prior keeps a one-line or chord-biased frame from moving the
    # lane centre (without it, at the 2.5 m look-ahead below, the tracked offset drifted 0.3 m off the truth
    # through the inner lane's first corner, 8.5 m radius, and the car left the centre by 0.42 m)
    lane_width_sigma_m: 0.1
    q_width: 0.00001
  # One setting for both lanes (issue 12): the largest contour of the whole ROI, not only of the followed
  # line's half. With the tracker the line's side comes from the tracked lane (not from follow_side), so a
  # line on either side can carry the lane where the other leaves the view.
  # (follow_side right with the half search failed the inner lane at s 19 m, left failed the outer lane.)
  follow_side: right  # pin (cfg default): sets lane/center's cx; pure pursuit steers on the lane model
  search_half_only: false
vehicle_controller:
  # the car steers the arc through the centre-line point 1.0 s ahead, 2.5-8 m: at the paper's speeds 2.5 m, the
  # near edge of the camera's view (the cfg default 3.5 m cuts the inner lane's 4 m corner by 0.30 m even on the
  # true lane; 2.5 m by 0.15 m: README, "Metric lane model, tracker and geometric steering")
  steering_law: pure_pursuit
  lookahead_time_s: 1.0
  lookahead_min_m: 2.5
