# One frame's lane-centre estimate from a lane_following detector (paper section VI),
# in the pixel coordinates of the detector's input image (x right, y down).
uint8 NO_LINES=0
uint8 ONE_LINE=1
uint8 TWO_LINES=2
uint8 HELD=3
std_msgs/Header header    # copied from the source camera frame (stamp = capture time)
string algorithm
uint8 status              # NO_LINES | ONE_LINE | TWO_LINES | HELD (= reusing earlier state)
float32 cx                # lane centre x (px); NaN when status == NO_LINES
float32 cy                # look-ahead row (px); NaN when status == NO_LINES
uint32 width              # input image width (px)
uint32 height             # input image height (px)
float32 midx              # image centre x (px) = width / 2
float32 offset            # (cx - midx) / midx in [-1, 1]; > 0: lane centre right of image centre
float32 lookahead         # (height - cy) / height in [0, 1]
uint8 line_count
float32[] lines           # line_count segments, flattened x1, y1, x2, y2 (px)
float32 confidence        # in [0, 1]
float32 processing_ms     # detector time for this frame
float32 age               # s from capture (header.stamp) to publication
bool stale                # true when the estimate is older than the detector's stale limit
