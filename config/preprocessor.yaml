# Initial Preprocessor values (names = cfg/Preprocessor.cfg); tune live with rqt_reconfigure or dynparam.
# These equal the cfg defaults, tuned for the ACTor camera (640x480, 2.0 m high, 36 deg pitch).
crop_top_frac: 0.45
blur_enable: true
blur_kernel: 5
threshold_lower: 180
threshold_upper: 255
