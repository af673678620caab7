# Copy of dbw_polaris_msgs/SteeringCmd (1.1.3): field order, types and constants are Dataspeed's,
# so the md5sum (905123e0b4f4261e0fc889af8c2e1e5a) equals theirs and a real DBW stack accepts it.

# Steering Wheel
float32 steering_wheel_angle_cmd        # rad, range -10.5 to 10.5
float32 steering_wheel_angle_velocity   # rad/s, range 0 to 17.5, 0 = default
float32 steering_wheel_torque_cmd       # Nm, range -60 to 60
uint8 cmd_type

# Enable
bool enable

# Clear driver overrides
bool clear

# Ignore driver overrides
bool ignore

# Enable calibration mode
bool calibrate

# Disable the driver override audible warning
bool quiet

# Alert driver with vibration or audible warning
bool alert

# Watchdog counter (optional)
uint8 count

uint8 CMD_ANGLE=0
uint8 CMD_TORQUE=1

float32 ANGLE_MAX=10.5        # rad, maximum angle
float32 VELOCITY_MAX=17.5     # rad/s, maximum velocity
float32 TORQUE_MAX=60.0       # Nm, maximum torque
