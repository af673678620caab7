#!/usr/bin/env python3
"""rostest: the dashboard page in a real headless Chromium over the closed loop (dashboard_browser.test).

Checked, in this order, through the page as a person uses it (selenium, Debian's /usr/bin/chromedriver):
the page loads and lists every reconfigure server; every parameter of every node (from each server's own
description, read here with dynamic_reconfigure's client) has its row; a slider moved with the keyboard
changes what ``dynparam get`` reports; a value below its minimum typed into the numeric entry shows the
server's refusal and reason while ``dynparam get`` keeps the old value; a live view receives frames; the
e-stop key (Escape) stops the driving vehicle: the first zero speed command arrives within 200 ms of the
key press (the page's own clock and this node's are the same machine's wall clock).

Screenshots (PNG) go to ``out/dashboard_test/`` of the repository. Waits are for conditions, with
generous timeouts for a loaded 2-core machine; the only timed assertion is the e-stop's, which the
issue sets (the controller stops in its e-stop callback, not on a timer).
"""
import ast
import os
import subprocess
import threading
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure.client import Client
from std_msgs.msg import String

from lane_following.msg import UlcCmd
from lane_following.resources import package_root

CHROMEDRIVER = "/usr/bin/chromedriver"
CHROMIUM = "/usr/bin/chromium"
NODES = ("/lane_detector", "/preprocessor", "/simulator", "/vehicle_controller")
TIMEOUT = 90.0  # s
ESTOP_BOUND_S = 0.2
# The repository itself (the workspace's package directory links to its entries): out/ is its gitignored folder.
SHOTS = os.path.join(os.path.dirname(os.path.realpath(os.path.join(package_root(), "package.xml"))), "out",
                     "dashboard_test")


def _wait(cond, timeout=TIMEOUT, what="condition", step=0.05):
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline and not rospy.is_shutdown():
        try:
            last = cond()
        except Exception as exc:  # noqa: BLE001 - e.g. an element not rendered yet
            last = exc
        if last and not isinstance(last, Exception):
            return last
        time.sleep(step)
    raise AssertionError("timed out after %.0f s waiting for %s (last: %r)" % (timeout, what, last))


def _dynparam_get(node, name):
    out = subprocess.run(["rosrun", "dynamic_reconfigure", "dynparam", "get", node], capture_output=True,
                         text=True, timeout=60, check=True).stdout
    return ast.literal_eval(out.strip())[name]


class DashboardBrowserTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("test_dashboard_browser")
        if not (os.access(CHROMEDRIVER, os.X_OK) and os.access(CHROMIUM, os.X_OK)):
            raise unittest.SkipTest("Debian's chromium and chromium-driver are not installed (scripts/setup.sh)")
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        os.makedirs(SHOTS, exist_ok=True)
        cls.ulc = []  # (wall time, linear_velocity)
        cls.status = {}
        cls.lock = threading.Lock()
        rospy.Subscriber("vehicle/ulc_cmd", UlcCmd, cls._on_ulc, queue_size=200)
        rospy.Subscriber("vehicle_controller/status", String, cls._on_status, queue_size=10)
        cls.url = _wait(lambda: rospy.get_param("/dashboard/url", None), what="the dashboard's ~url")
        opts = webdriver.ChromeOptions()
        for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                    "--window-size=1500,1000"):
            opts.add_argument(arg)
        opts.binary_location = CHROMIUM
        cls.driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
        cls.driver.set_script_timeout(30)

    @classmethod
    def tearDownClass(cls):
        driver = getattr(cls, "driver", None)
        if driver is not None:
            driver.quit()

    @classmethod
    def _on_ulc(cls, msg):
        with cls.lock:
            cls.ulc.append((time.time(), msg.linear_velocity))

    @classmethod
    def _on_status(cls, msg):
        import json

        with cls.lock:
            cls.status = json.loads(msg.data)

    def record(self, key, value):
        """Appends a measured figure to out/dashboard_test/measurements.json (with the load average)."""
        import json

        path = os.path.join(SHOTS, "measurements.json")
        try:
            with open(path) as fh:
                data = json.load(fh)
        except (OSError, ValueError):
            data = []
        data.append({"what": key, "value": round(value, 1), "loadavg_1min": os.getloadavg()[0],
                     "time": time.strftime("%Y-%m-%d %H:%M:%S")})
        with open(path, "w") as fh:
            json.dump(data, fh, indent=1)

    def js(self, script, *args):
        return self.driver.execute_script(script, *args)

    def shot(self, name):
        path = os.path.join(SHOTS, name + ".png")
        self.assertTrue(self.driver.save_screenshot(path), path)
        return path

    def select_node(self, node):
        from selenium.webdriver.support.ui import Select

        Select(self.driver.find_element("id", "node-select")).select_by_value(node)
        _wait(lambda: self.js("return document.querySelector('#params .param') && "
                              "document.querySelector('#params .param').dataset.node") == node, what=node)

    def row(self, name):
        return self.driver.find_element("css selector", "#params .param[data-name='%s']" % name)

    def row_msg(self, name):
        return self.row(name).find_element("css selector", ".msg").text

    def test_1_every_node_and_parameter(self):
        self.driver.get(self.url)
        listed = _wait(lambda: (lambda o: o if set(NODES) <= set(o) else None)(
            self.js("return Array.from(document.querySelectorAll('#node-select option')).map(o => o.value)")),
            what="every reconfigure server in the node list")
        self.assertTrue(set(NODES) <= set(listed), listed)
        for node in NODES:
            expected = {p["name"] for p in Client(node, timeout=30).get_parameter_descriptions(timeout=30)}
            self.assertTrue(expected, node)
            self.select_node(node)
            shown = set(self.js("return Array.from(document.querySelectorAll('#params .param'))"
                                ".map(r => r.dataset.name)"))
            self.assertEqual(shown, expected, node)
        self.shot("1_parameters")

    def test_2_slider_changes_dynparam(self):
        from selenium.webdriver.common.keys import Keys

        self.driver.get(self.url)
        _wait(lambda: self.js("return document.querySelectorAll('#node-select option').length") >= len(NODES))
        self.select_node("/preprocessor")
        # threshold_lower: the fixed threshold's, unused in adaptive mode (the default), so the loop drives on
        # (a crop change would change the lane estimate's image size, which the controller refuses until re-arm).
        before = _dynparam_get("/preprocessor", "threshold_lower")
        slider = self.row("threshold_lower").find_element("css selector", "input[type=range]")
        slider.click()  # focus (a click may move it too)
        for _ in range(5):
            slider.send_keys(Keys.ARROW_LEFT)
        _wait(lambda: self.js("return window.dashboardState.pending") == 0 and "accepted" in self.row_msg(
            "threshold_lower"), what="the accepted value on the page")
        shown = self.row_msg("threshold_lower")
        on_page = int(self.row("threshold_lower").find_element("css selector", "input.entry").get_attribute("value"))
        after = _dynparam_get("/preprocessor", "threshold_lower")
        self.assertNotEqual(after, before)
        self.assertEqual(int(shown.split()[1]), after)  # "accepted 175 (12 ms)"
        self.assertEqual(on_page, after)
        lat = self.js("return window.dashboardState.latencies.slice(-1)[0].ms")
        rospy.loginfo("slider -> accepted value shown: %.0f ms (last of the key presses)", lat)
        self.record("slider_last_ms", lat)
        self.shot("2_slider")

    def test_3_invalid_value_shows_rejection(self):
        from selenium.webdriver.common.keys import Keys

        self.driver.get(self.url)
        _wait(lambda: self.js("return document.querySelectorAll('#node-select option').length") >= len(NODES))
        self.select_node("/vehicle_controller")
        before = _dynparam_get("/vehicle_controller", "sensitivity")
        entry = self.row("sensitivity").find_element("css selector", "input.entry")
        entry.send_keys(Keys.CONTROL, "a")
        entry.send_keys("0.01\n")
        text = _wait(lambda: "rejected" in self.row_msg("sensitivity") and self.row_msg("sensitivity"),
                     what="the rejection on the page")
        self.assertIn("below its minimum 0.05", text)
        self.assertEqual(_dynparam_get("/vehicle_controller", "sensitivity"), before)
        self.assertAlmostEqual(float(entry.get_attribute("value")), before)  # the entry snapped back
        self.shot("3_rejected")

    def test_4_live_view_and_estop(self):
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.keys import Keys

        self.driver.get(self.url)
        _wait(lambda: "/image_raw" in self.js("return window.dashboardState.images"), what="image topics")
        self.js("window.dashboardWatch(0, '/image_raw'); window.dashboardWatch(1, '/lane/debug');")
        _wait(lambda: self.js("return window.dashboardState.frames[0]") >= 5, what="frames in the image view")
        _wait(lambda: self.js("return window.dashboardState.frames[1]") >= 3, what="frames in the debug view")
        naturals = self.js("return document.querySelector('.view-img').naturalWidth")
        self.assertEqual(naturals, 640)  # a decoded JPEG of the simulator's camera
        # Driving: armed from the page (Disarm, then Arm and its confirmation), which also clears a latched
        # stop (a DBW disengaged by a heartbeat late on the loaded machine latches until re-arm); tried again
        # if the loaded machine stops it before it drives.
        for attempt in range(3):
            self.arm_from_page()
            try:
                _wait(lambda: self._speed_cmd_positive(), timeout=45, what="the vehicle driving (speed command > 0)")
                break
            except AssertionError:
                if attempt == 2:
                    raise
        time.sleep(2.0)  # a few seconds of plot
        self.shot("4_driving")
        ActionChains(self.driver).send_keys(Keys.ESCAPE).perform()
        pressed = _wait(lambda: self.js("return window.dashboardState.estopPressedAt"), what="the key press")
        pressed_s = pressed / 1000.0
        first_zero = _wait(lambda: next((t for t, v in list(self.ulc) if t >= pressed_s and v == 0.0),
                                        None), timeout=10, what="a zero speed command after the e-stop")
        latency = first_zero - pressed_s
        rospy.loginfo("e-stop key -> first zero speed command: %.0f ms", 1000 * latency)
        self.record("estop_ms", 1000 * latency)
        self.assertLessEqual(latency, ESTOP_BOUND_S)
        _wait(lambda: self.status.get("estop_latched") is True, what="the controller reporting the e-stop")
        _wait(lambda: "E-STOP latched" in self.driver.find_element("id", "st-estop").text,
              what="the page showing the controller's e-stop")
        later = _wait(lambda: [v for t, v in list(self.ulc) if t > first_zero + 0.5][:20], timeout=30,
                      what="speed commands 0.5 s after the e-stop")
        self.assertTrue(all(v == 0.0 for v in later), later)  # latched: it stays stopped
        self.shot("5_estop")

    def test_5_save_and_load_preset(self):
        import urllib.request

        import yaml

        self.driver.get(self.url)
        _wait(lambda: self.js("return document.querySelectorAll('#node-select option').length") >= len(NODES))
        self.select_node("/preprocessor")
        href = self.driver.find_element("id", "preset-save").get_attribute("href")
        with urllib.request.urlopen(href, timeout=60) as r:  # what "save preset" downloads
            saved = yaml.safe_load(r.read().decode())
        current = _dynparam_get("/preprocessor", "threshold_lower")
        self.assertEqual(list(saved), ["preprocessor"])
        self.assertEqual(saved["preprocessor"].get("threshold_lower", 180), current)
        new_value = 150 if current != 150 else 151
        saved["preprocessor"]["threshold_lower"] = new_value
        path = os.path.join(SHOTS, "preset_preprocessor.yaml")
        with open(path, "w") as fh:
            yaml.safe_dump(saved, fh)
        before = ast.literal_eval(subprocess.run(["rosrun", "dynamic_reconfigure", "dynparam", "get", "/preprocessor"],
                                                 capture_output=True, text=True, timeout=60).stdout.strip())
        upload = self.driver.find_element("id", "preset-load")
        self.js("arguments[0].style.display = 'inline'", upload)  # the label hides it; a person clicks the label
        upload.send_keys(path)
        _wait(lambda: "loaded" in self.driver.find_element("id", "preset-msg").text, what="the preset loaded")
        after = _wait(lambda: (lambda v: v if v["threshold_lower"] == new_value else None)(ast.literal_eval(
            subprocess.run(["rosrun", "dynamic_reconfigure", "dynparam", "get", "/preprocessor"], capture_output=True,
                           text=True, timeout=60).stdout.strip())), what="dynparam get to show the loaded value")
        changed = sorted(k for k in before if k != "groups" and before[k] != after[k])
        self.assertEqual(changed, ["threshold_lower"])  # the rest of the saved preset is what was there
        self.shot("6_preset")

    def arm_from_page(self):
        self.driver.find_element("id", "btn-disarm").click()
        _wait(lambda: self.status.get("armed") is False, what="the controller reporting disarmed")
        self.driver.find_element("id", "btn-arm").click()
        alert = _wait(lambda: self.driver.switch_to.alert, what="the confirmation")
        self.assertIn("Arm the vehicle", alert.text)
        alert.accept()
        _wait(lambda: self.status.get("armed") is True, what="the controller reporting armed")
        _wait(lambda: self.driver.find_element("id", "st-armed").text == "ARMED", what="the page showing ARMED")

    def _speed_cmd_positive(self):
        with self.lock:
            recent = [v for t, v in self.ulc if t > time.time() - 1.0]
        return len(recent) >= 5 and all(v > 0.0 for v in recent[-5:])


if __name__ == "__main__":
    rostest.rosrun("lane_following", "test_dashboard_browser", DashboardBrowserTest)
