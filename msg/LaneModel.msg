# The metric lane estimate of a lane_following lane detector (beyond the paper), in the vehicle frame
# (x forward, y left, origin at the rear-axle centre; REP 103). Published on lane/model beside lane/center,
# with the same header. Signs as sim/truth: + = vehicle left of the centre / pointing left / lane turning left.
uint8 NONE=0              # nothing measured and no tracker state
uint8 MEASURED=1          # this frame alone (tracker off)
uint8 TRACKED=2           # the tracker fused lines of this frame
uint8 PREDICTED=3         # the tracker carried its state over a frame without accepted lines
uint8 LOST=4              # the tracker saw no accepted line for loss_distance_m
std_msgs/Header header    # copied from the source camera frame (stamp = capture time)
string algorithm
uint8 status
float32 lateral_offset            # m, vehicle (rear axle) from the lane centre, + = left; NaN when NONE / LOST
float32 lateral_offset_variance   # m^2
float32 heading_error             # rad, vehicle yaw - lane tangent yaw, + = pointing left
float32 heading_error_variance    # rad^2
float32 curvature                 # 1/m, lane curvature at the foot point, + = turning left
float32 curvature_variance        # 1/m^2
float32 lane_width                # m
float32 lane_width_variance       # m^2
float32 confidence                # in [0, 1]; decays while blind, 0 when NONE / LOST
uint8 lines_used                  # lines of this frame accepted
uint8 lines_rejected              # lines of this frame rejected by the tracker's gate
float32 blind_distance            # m driven since the last accepted line
