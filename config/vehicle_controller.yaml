# Initial vehicle_controller values (names = cfg/VehicleController.cfg), the ACTor's.
# drive_on stays false here: a real car is armed explicitly (rqt_reconfigure / dynparam).
drive_on: false
mode: dbw
steering_ratio: 16.2
max_road_wheel_angle_deg: 37.0
steering_wheel_velocity_deg: 300.0
heartbeat_period: 0.02
stale_timeout: 0.15
no_lines_timeout: 1.0
