#!/usr/bin/env python3
"""Test node: renders a few synthetic road frames (our own generator) into ~out_dir, atomically.

The camera node under test is pointed at ~out_dir and retries until it exists.
"""
import os
import shutil
import tempfile

import cv2
import rospy

from lane_following.synth import make_scene_set, render_road


def main():
    rospy.init_node("write_test_frames")
    out_dir = rospy.get_param("~out_dir")
    n = int(rospy.get_param("~n", 5))
    tmp = tempfile.mkdtemp(prefix=".frames_", dir=os.path.dirname(out_dir) or ".")
    for i, scene in enumerate(make_scene_set(n, seed=3)):
        cv2.imwrite(os.path.join(tmp, "%03d.png" % i), render_road(scene).image)
    shutil.rmtree(out_dir, ignore_errors=True)
    os.rename(tmp, out_dir)
    rospy.loginfo("write_test_frames: %d frames in %s", n, out_dir)


if __name__ == "__main__":
    main()
