# Copy of dbw_polaris_msgs/SteeringReport (md5 d69c596b4b3137253a040eceaaa57690).
Header header

# Steering Wheel
float32 steering_wheel_angle      # rad
float32 steering_wheel_cmd        # rad or Nm
float32 steering_wheel_torque     # Nm
uint8 steering_wheel_cmd_type
uint8 CMD_ANGLE=0
uint8 CMD_TORQUE=1

# Vehicle Speed
float32 speed                     # m/s

# Status
bool enabled  # Enabled
bool override # Driver override
bool timeout  # Command timeout

# Faults
bool fault_wdc
bool fault_bus1
bool fault_bus2
bool fault_calibration
bool fault_power
