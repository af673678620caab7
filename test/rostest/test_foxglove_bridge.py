#!/usr/bin/env python3
"""rostest: the Foxglove bridge speaks the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1).

A plain WebSocket client (websocket-client) connects with the protocol's subprotocol, reads serverInfo
(the Parameters capability) and the advertised channels, subscribes to /image_raw and /lane/center, and
receives binary messageData frames (opcode 1, subscription id, timestamp, payload): the image's payload holds a
JPEG (its start-of-image marker and a decodable 640x480 picture), the lane estimate's is the LaneCenter as JSON.
Then it sets /vehicle_controller/sensitivity by setParameters and reads the accepted value both from the
reply (parameterValues) and from dynamic_reconfigure (waiting for its parameter_updates, which race the
reply); a value below the cfg minimum comes back unchanged.
"""
import json
import struct
import time
import unittest

import cv2
import numpy as np
import rospy
import rostest
import websocket
from dynamic_reconfigure.client import Client

TIMEOUT = 90.0  # s


class FoxgloveBridgeTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_foxglove_bridge")
        deadline = time.monotonic() + TIMEOUT
        port = None
        while port is None and time.monotonic() < deadline:
            port = rospy.get_param("/foxglove_bridge/port_bound", None)
            time.sleep(0.2)
        assert port, "no ~port_bound from the bridge"
        cls.ws = websocket.create_connection("ws://127.0.0.1:%d" % port, subprotocols=["foxglove.sdk.v1"],
                                             timeout=TIMEOUT)
        cls.pending = []

    @classmethod
    def tearDownClass(cls):
        cls.ws.close()

    def recv_until(self, pred, what, timeout=TIMEOUT):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            opcode, data = self.ws.recv_data()
            msg = json.loads(data) if opcode == websocket.ABNF.OPCODE_TEXT else data
            if pred(msg):
                return msg
        raise AssertionError("timed out waiting for %s" % what)

    def test_1_subscribe_image_and_lane_then_set_parameter(self):
        info = self.recv_until(lambda m: isinstance(m, dict) and m.get("op") == "serverInfo", "serverInfo")
        self.assertIn("parameters", info["capabilities"])
        channels = {}

        def advertised(m):
            if isinstance(m, dict) and m.get("op") == "advertise":
                channels.update({c["topic"]: c for c in m["channels"]})
            return "/image_raw" in channels and "/lane/center" in channels

        self.recv_until(advertised, "the advertised channels")
        self.assertEqual(channels["/image_raw"]["schemaName"], "foxglove.CompressedImage")
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": 1, "channelId": channels["/image_raw"]["id"]},
            {"id": 2, "channelId": channels["/lane/center"]["id"]}]}))
        got = {}

        def data(m):
            if isinstance(m, bytes) and m[0] == 1:
                sub_id, _ts = struct.unpack_from("<IQ", m, 1)
                got.setdefault(sub_id, m[13:])
            return 1 in got and 2 in got

        self.recv_until(data, "an image and a lane estimate")
        image = got[1]
        start = image.find(b"\xff\xd8\xff")
        self.assertGreaterEqual(start, 0, "no JPEG in the CompressedImage payload")
        end = image.rfind(b"\xff\xd9")
        picture = cv2.imdecode(np.frombuffer(image[start:end + 2], np.uint8), cv2.IMREAD_COLOR)
        self.assertIsNotNone(picture)
        self.assertEqual(picture.shape[:2], (480, 640))
        lane = json.loads(got[2].decode())
        self.assertEqual(lane["width"], 640)
        self.assertIn(lane["status"], (0, 1, 2, 3))

        client = Client("/vehicle_controller", timeout=30)
        name = "/vehicle_controller/sensitivity"
        deadline = time.monotonic() + TIMEOUT
        while True:  # until the bridge has found the controller's reconfigure server
            self.ws.send(json.dumps({"op": "getParameters", "id": "get", "parameterNames": [name]}))
            reply = self.recv_until(lambda m: isinstance(m, dict) and m.get("op") == "parameterValues"
                                    and m.get("id") == "get", "the getParameters reply")
            if any(p["name"] == name for p in reply["parameters"]):
                break
            self.assertLess(time.monotonic(), deadline, "the bridge never listed %s" % name)
            time.sleep(0.5)
        for value, expect in ((0.9, 0.9), (0.01, 0.9)):  # 0.01 is below the minimum 0.05: refused
            self.ws.send(json.dumps({"op": "setParameters", "id": "set-%s" % value,
                                     "parameters": [{"name": name, "value": value}]}))
            reply = self.recv_until(lambda m, v=value: isinstance(m, dict) and m.get("op") == "parameterValues"
                                    and m.get("id") == "set-%s" % v, "the setParameters reply")
            values = {p["name"]: p["value"] for p in reply["parameters"]}
            self.assertAlmostEqual(values[name], expect)
            # The bridge's set reaches this node's client on parameter_updates, a ROS topic that races the
            # WebSocket reply: wait for it (the refused value must not appear in the meantime either).
            seen = []
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                seen.append(client.get_configuration(timeout=30)["sensitivity"])
                self.assertNotAlmostEqual(seen[-1], 0.01, msg="the refused value was applied")
                if abs(seen[-1] - expect) < 1e-9:
                    break
                time.sleep(0.05)
            self.assertAlmostEqual(seen[-1], expect, msg="dynamic_reconfigure saw %s" % seen[-5:])


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_foxglove_bridge", FoxgloveBridgeTest)
