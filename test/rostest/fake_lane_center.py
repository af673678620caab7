#!/usr/bin/env python3
"""Test node: publishes LaneCenter at ~rate Hz with the lane centre ~offset_px right of the image centre.

Publishing pauses while std_msgs/Bool True arrives on fake/pause (to simulate a detector that stops).
"""
import rospy
from std_msgs.msg import Bool

from lane_following.msg import LaneCenter


def main():
    rospy.init_node("fake_lane_center")
    rate_hz = float(rospy.get_param("~rate", 10.0))
    offset_px = float(rospy.get_param("~offset_px", 60.0))
    pub = rospy.Publisher("lane/center", LaneCenter, queue_size=1)
    state = {"paused": False}
    rospy.Subscriber("fake/pause", Bool, lambda m: state.update(paused=bool(m.data)), queue_size=1)
    rate = rospy.Rate(rate_hz)
    while not rospy.is_shutdown():
        if not state["paused"]:
            m = LaneCenter()
            m.header.stamp = rospy.Time.now()
            m.header.frame_id = "camera"
            m.algorithm = "fake"
            m.status = LaneCenter.TWO_LINES
            m.width, m.height = 640, 264
            m.midx = 320.0
            m.cx, m.cy = 320.0 + offset_px, 132.0
            m.offset = offset_px / 320.0
            m.lookahead = 0.5
            m.confidence = 1.0
            pub.publish(m)
        rate.sleep()


if __name__ == "__main__":
    main()
