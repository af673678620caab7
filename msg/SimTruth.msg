# Ground truth of the lane_following simulator (not available on a real vehicle).
std_msgs/Header header
string lane                 # outer | inner
float64 s                   # m, arc length of the rear axle's foot point on the lane
float64 cte                 # m, signed cross-track error of the rear axle, + = left of the centreline
float64 heading_error       # rad, vehicle yaw - lane tangent yaw, + = pointing left
float64 curvature           # 1/m, lane curvature at s
float64 speed               # m/s
bool out_of_lane            # a wheel centre is beyond a lane boundary now
uint32 departures           # lane departures since the start
float64 max_abs_cte         # m
uint32 laps                 # completed laps
float64[] lap_times         # s, each completed lap
float64 lap_fraction        # of the current lap
float64 distance            # m travelled
