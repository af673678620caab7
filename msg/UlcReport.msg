# Copy of dataspeed_ulc_msgs/UlcReport (md5 736e1af2387f6f861087797282d1a3e5).
std_msgs/Header header

# Status
bool pedals_enabled
bool steering_enabled
bool coasting
bool speed_preempted
bool steering_preempted
bool override_latched
bool timeout

# Steering mode
uint8 YAW_RATE_MODE=0
uint8 CURVATURE_MODE=1
uint8 steering_mode

# Pedals mode
uint8 SPEED_MODE=0
uint8 ACCEL_MODE=1
uint8 pedals_mode

# Values
float32 speed_ref                 # m/s
float32 speed_meas                # m/s
float32 accel_ref                 # m/s^2
float32 accel_meas                # m/s^2
float32 max_steering_angle        # rad
float32 max_steering_vel          # rad/s
