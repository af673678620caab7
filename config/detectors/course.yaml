# Detector preset for the ACTor course camera (640x480, focal 440 px, 2.0 m high, 36 deg pitch; Lot H
# lanes 3 m wide, paint 0.12 m, dashed centre line). Every value equals its cfg default: the cfgs are tuned
# for this camera (test/unit/test_detectors_contract.py checks that they agree). Sections: preprocessor
# (cfg/Preprocessor.cfg) and one per detector (its cfg). Use: `lanefollow detect --config course ...`.

preprocessor:  # cfg/Preprocessor.cfg
  # roi
  crop_top_frac: 0.45
  crop_bottom_frac: 1.0
  crop_left_frac: 0.0
  crop_right_frac: 1.0
  # median_blur
  blur_enable: true
  blur_kernel: 5
  # grayscale
  grayscale_enable: true
  # white_threshold
  threshold_enable: true
  threshold_lower: 180
  threshold_upper: 255
  # polygon_mask
  mask_enable: false
  mask_polygon: "0.0,1.0;0.35,0.0;0.65,0.0;1.0,1.0"
  # perspective_warp
  warp_enable: false
  warp_src: "0.35,0.0;0.65,0.0;1.0,1.0;0.0,1.0"
  warp_dst_margin_frac: 0.25
  # canny
  canny_enable: false
  canny_low: 50
  canny_high: 150
  # debug
  debug_overlay: true

largest_contour:  # cfg/LargestContour.cfg
  # morphology
  dilate_iterations: 3
  dilate_kernel_px: 5
  # contour
  follow_side: "right"
  search_half_only: true
  min_area_frac: 0.002
  # geometry
  offset_top_frac: 0.28
  offset_bottom_frac: 0.53

lsrl:  # cfg/Lsrl.cfg
  # birds_eye
  src_top_y_frac: 0.0
  src_bottom_y_frac: 1.0
  src_top_center_x_frac: 0.5
  src_top_half_width_frac: 0.422
  src_bottom_center_x_frac: 0.5
  src_bottom_half_width_frac: 0.796
  warp_width_frac: 0.5
  warp_height_frac: 1.0
  # canny
  canny_low: 50
  canny_high: 150
  # hough
  hough_rho_px: 1.0
  hough_theta_deg: 1.0
  hough_threshold: 15
  min_line_length_px: 10
  max_line_gap_px: 10
  # filter
  min_abs_slope: 1.5
  # fit
  min_side_points: 10
  lookahead_frac: 0.5
  dynamic_midpoint: true
  fallback: "lane_width"
  lane_width_frac: 0.667

kmeans:  # cfg/KMeans.cfg
  # search
  search_row_frac: 0.5
  band_half_frac: 0.008
  column_min_frac: 0.5
  # filter
  min_run_px: 8
  max_run_frac: 0.1
  max_white_frac: 0.5
  max_points: 256
  # cluster
  min_lane_gap_frac: 0.15
  lane_width_frac: 0.81
  warm_start: true
  max_held_frames: 30

dbscan:  # cfg/Dbscan.cfg
  # edges
  canny_enable: true
  canny_low: 50
  canny_high: 150
  # hough
  hough_rho_px: 1.0
  hough_theta_deg: 2.0
  hough_threshold: 20
  min_line_length_px: 10
  max_line_gap_px: 10
  # filter
  min_abs_slope: 0.5
  extension_factor: 2.0
  extension_max_length_px: 100
  # sampling
  line_thickness_px: 2
  percent_downsample: 10.0
  max_points: 200
  # cluster
  eps_px: 40.0
  min_samples: 3
  min_cluster_points: 10
  centre_mode: "common_row"
  # one_line
  offset_top_frac: 0.28
  offset_bottom_frac: 0.53
