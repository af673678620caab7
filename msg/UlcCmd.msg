# Copy of dataspeed_ulc_msgs/UlcCmd (with pedals_mode; md5 c077cb9e394f275987b41811e66c5a76).

# Enable and clear flags
bool clear
bool enable_pedals
bool enable_steering
bool enable_shifting
bool shift_from_park
bool coast_decel

# Longitudinal command
float64 linear_velocity           # m/s
float64 accel_cmd                 # m/s^2 (ACCEL_MODE)

# Longitudinal limits
float64 linear_accel              # m/s^2
float64 linear_decel              # m/s^2
float64 jerk_limit_throttle       # m/s^3
float64 jerk_limit_brake          # m/s^3

# Lateral command
float64 yaw_command               # rad/s (YAW_RATE_MODE) or 1/m (CURVATURE_MODE)

# Lateral limits
float64 angular_accel             # rad/s^2
float64 lateral_accel             # m/s^2

# Steering mode
uint8 YAW_RATE_MODE=0
uint8 CURVATURE_MODE=1
uint8 steering_mode

# Pedals mode
uint8 SPEED_MODE=0
uint8 ACCEL_MODE=1
uint8 pedals_mode
