# Initial simulator values (names = cfg/Simulator.cfg): the ACTor (Polaris GEM e2 + Dataspeed DBW) on Lot H.
wheelbase: 1.75
steering_ratio: 16.2
max_road_wheel_angle_deg: 37.0
dbw_timeout: 0.1
camera_rate: 30.0
imu_rate: 100.0
gps_rate: 10.0
