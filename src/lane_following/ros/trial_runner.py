"""Trial runner, ROS mode (``lanefollow trial --ros``; paper section VIII): the real nodes, in real time.

Per attempt, on a private ROS master (a free port, so several runs and teammates never share one):

1. ``rosbag record`` of the trial topics (:data:`RECORD_TOPICS`; the camera only with ``--record-camera``),
   started first and waited for, so the bag holds the whole attempt;
2. ``roslaunch lane_following lane_following.launch vehicle:=sim lane_detector:=A lane:=L course:=C
   condition:=X speed:=V [preset:=P]``: simulator + preprocessor + lane_detector + vehicle_controller; the
   attempt's start arc length and seed go to the parameter server first (``/simulator/start_s``,
   ``/simulator/seed``; the simulator's dynamic_reconfigure server reads them at start);
3. this process, a rospy node ``/trial_runner``, watches ``sim/truth`` with
   :class:`~lane_following.evaluation.attempt.AttemptJudge`: a lane departure, the laps done, a stop or the
   time limit ends the attempt;
4. recorder and launch are stopped (SIGINT: the bag is closed, the nodes run their shutdown hooks) and the bag
   is scored by :func:`~lane_following.evaluation.ros_trial.score_bag` with the same rules.

Up to ``attempts`` attempts, each at a new start point (drawn as the lock-step trial draws them) with its own
seed; the comfort metrics come from the final attempt's bag
(:func:`~lane_following.evaluation.comfort.analyze_bag`).  Every process started here is stopped in a
``finally`` (Ctrl-C and SIGTERM included) and dies with this process even on SIGKILL (``PR_SET_PDEATHSIG``).

Subscribes: /sim/truth (lane_following/SimTruth).
Parameters set: /simulator/start_s, /simulator/seed, and /vehicle_controller/speed_limit for speeds above
    the cfg default of 3 m/s; the node namespaces are cleared between attempts.

rospy can be initialised once per process, so one process runs one ROS-mode trial.

Real time needs the CPU: the controller's 50 Hz heartbeat must reach the (simulated) DBW within its 0.1 s
timeout.  On a machine saturated by other work the nodes starve, the DBW disengages and the vehicle stops;
the attempt then ends as ``"stopped"`` with ``end_detail`` saying "DBW disengaged", and ``max_command_gap_s``
in the result shows the longest gap between recorded SteeringCmds.  The lock-step trial has no such limit.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, List, Optional

import numpy as np
import rosgraph
import rospy

from lane_following.evaluation.attempt import (
    STARTUP_TIMEOUT_S,
    AttemptJudge,
    TrialError,
    TruthSample,
    time_limit_s,
)
from lane_following.evaluation.processes import (
    ManagedProcess,
    RosModeError,
    free_port,
    master_uri,
    ros_environment,
    wait_for_master,
)
from lane_following.evaluation.ros_trial import BagScore, RosTrialPlan, RosTrialResult, score_bag
from lane_following.msg import SimTruth

RECORD_TOPICS = ("/sim/truth", "/lane/center", "/vehicle/imu/data_raw", "/vehicle/gps/fix", "/vehicle/steering_cmd",
                 "/vehicle/ulc_cmd", "/vehicle/steering_report", "/vehicle/ulc_report", "/vehicle/dbw_enabled",
                 "/vehicle/enable", "/vehicle/disable", "/odom", "/rosout")
CAMERA_TOPICS = ("/image_raw", "/camera_info")
NODE_NAMESPACES = ("/simulator", "/preprocessor", "/lane_detector", "/vehicle_controller")
RECORDER = "/trial_recorder"
DEFAULT_SPEED_LIMIT = 3.0  # m/s, cfg/VehicleController.cfg's speed_limit default
TRUTH_SILENCE_S = 10.0  # s without sim/truth after it started: the simulator hung
POLL_S = 0.2  # s


class TruthMonitor:
    """Feeds ``sim/truth`` into the current attempt's judge (the rospy callback thread does the judging)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._judge: Optional[AttemptJudge] = None
        self.count = 0
        self.last_wall: Optional[float] = None
        self.error: Optional[str] = None
        self.sub = rospy.Subscriber("/sim/truth", SimTruth, self._on_truth, queue_size=500)

    def arm(self, judge: AttemptJudge) -> None:
        with self._lock:
            self._judge, self.count, self.last_wall, self.error = judge, 0, None, None

    def disarm(self) -> None:
        with self._lock:
            self._judge = None

    def _on_truth(self, msg: SimTruth) -> None:
        with self._lock:
            if self._judge is None:
                return
            try:
                sample = TruthSample.from_msg(msg)
            except TrialError as exc:
                self.error = str(exc)
                return
            self.count += 1
            self.last_wall = time.monotonic()
            self._judge.update(sample)


def _record_binary() -> str:
    """rosbag's ``record`` executable itself: the ``rosbag record`` Python wrapper exits on SIGINT before
    ``record`` has closed the bag (and fails outright when SIGINT was ignored at its start)."""
    try:
        import roslib.packages

        found = roslib.packages.find_node("rosbag", "record")
    except Exception:  # noqa: BLE001 - rospkg raises several types; fall back to the wrapper's name
        found = []
    if not found:
        raise RosModeError("rosbag's record executable not found (is ROS rosbag installed?)")
    return found[0]


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt("signal %d" % signum)


class _Progress:
    """A tqdm bar on stderr (stdout may carry --json); nothing when quiet or tqdm is missing."""

    def __init__(self, desc: str, quiet: bool) -> None:
        self._bar: Any = None
        if not quiet:
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=100.0, desc=desc, file=sys.stderr, leave=False,
                                 bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}")
            except ImportError:  # pragma: no cover
                pass
        self._n = 0.0

    def update_to(self, frac: float) -> None:
        if self._bar is not None and 100.0 * frac > self._n:
            self._bar.update(100.0 * frac - self._n)
            self._n = 100.0 * frac

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


class RosTrialRunner:
    """Runs one ROS-mode trial (see the module docstring); :meth:`run` does it all and cleans up."""

    def __init__(self, plan: RosTrialPlan, quiet: bool = False) -> None:
        self.plan = plan
        self.quiet = quiet
        self.env = ros_environment()
        self.port = free_port()
        self.uri = master_uri(self.port)
        self.env["ROS_MASTER_URI"] = self.uri
        self._procs: List[ManagedProcess] = []
        self._master_api: Any = None
        self.monitor: Optional[TruthMonitor] = None

    # -- the trial -----------------------------------------------------------------------------
    def run(self) -> RosTrialResult:
        if rospy.core.is_initialized():
            raise RosModeError("rospy is already initialised in this process: one ROS-mode trial per process")
        plan = self.plan
        os.makedirs(plan.out_dir, exist_ok=True)
        os.makedirs(os.path.dirname(plan.bag), exist_ok=True)
        from lane_following.sim.world import make_course

        lane_len = float(make_course(plan.course, seed=plan.seed).lanes[plan.lane].length_m)
        limit = time_limit_s(plan.laps, lane_len, plan.speed, plan.time_limit_factor)
        in_main = threading.current_thread() is threading.main_thread()
        # Ctrl-C and SIGTERM end the run through the finally below; SIGINT too when the shell started this in
        # the background with SIGINT ignored.
        old_handlers = {sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)} \
            if in_main else {}
        old_uri = os.environ.get("ROS_MASTER_URI")
        os.environ["ROS_MASTER_URI"] = self.uri
        try:
            master = self._start("roscore", ["roscore", "-p", str(self.port)], "roscore.log")
            wait_for_master(self.uri, timeout=60.0, alive=master)
            rospy.init_node("trial_runner", argv=["trial_runner", "__master:=" + self.uri], disable_signals=True)
            self._master_api = rosgraph.Master("/trial_runner", master_uri=self.uri)
            self.monitor = TruthMonitor()
            rng = np.random.default_rng(plan.seed)
            scores: List[BagScore] = []
            for k in range(plan.attempts):
                # As the lock-step trial: attempt 1 at the start line, retries wherever, each its own seed.
                start_s = 0.0 if k == 0 else float(rng.uniform(0.0, lane_len))
                score = self._attempt(k, start_s, plan.seed + 1000 * k, limit)
                scores.append(score)
                if score.attempt.completed:
                    break
            from lane_following.evaluation.comfort import analyze_bag

            comfort = analyze_bag(scores[-1].bag, target_speed=plan.speed).to_dict()
            return RosTrialResult(algorithm=plan.algorithm, lane=plan.lane, speed=plan.speed, laps=plan.laps,
                                  course=plan.course, conditions=tuple(c for c in plan.condition.split(",") if c),
                                  attempts=len(scores), completed=scores[-1].attempt.completed,
                                  attempt_results=tuple(s.attempt for s in scores), comfort=comfort,
                                  bags=tuple(s.bag for s in scores),
                                  pipeline_ms=tuple(v for s in scores for v in s.pipeline_ms),
                                  max_command_gap_s=tuple(s.max_command_gap_s for s in scores))
        finally:
            if rospy.core.is_initialized():
                rospy.signal_shutdown("trial finished")
            for proc in reversed(self._procs):
                proc.stop()
            self._procs = []
            if old_uri is None:
                os.environ.pop("ROS_MASTER_URI", None)
            else:
                os.environ["ROS_MASTER_URI"] = old_uri
            for sig, handler in old_handlers.items():
                signal.signal(sig, handler)

    def _attempt(self, k: int, start_s: float, seed: int, limit: float) -> BagScore:
        plan = self.plan
        assert self.monitor is not None
        self._reset_params(start_s, seed)
        bag = plan.bag_path(k)
        for stale in (bag, bag + ".active"):
            if os.path.exists(stale):
                os.remove(stale)
        topics = list(RECORD_TOPICS) + (list(CAMERA_TOPICS) if plan.record_camera else [])
        tag = "attempt%d" % (k + 1)
        live_reason: Optional[str] = None
        recorder = self._start("rosbag record", [_record_binary(), "-O", bag, "__name:=" + RECORDER.lstrip("/")]
                               + topics, "rosbag_%s.log" % tag)
        launch: Optional[ManagedProcess] = None
        bar = _Progress("%s %s lane, attempt %d/%d" % (plan.algorithm, plan.lane, k + 1, plan.attempts), self.quiet)
        try:
            self._wait_recorder(recorder)
            where = [plan.launch] if os.path.isabs(plan.launch) else ["lane_following", plan.launch]
            argv = ["roslaunch"] + where + ["vehicle:=sim",
                    "lane_detector:=" + plan.algorithm, "lane:=" + plan.lane, "course:=" + plan.course,
                    "condition:=" + plan.condition, "speed:=%r" % plan.speed]
            if plan.preset:
                argv.append("preset:=" + plan.preset)
            launch = self._start("roslaunch", argv, "roslaunch_%s.log" % tag)
            judge = AttemptJudge(plan.laps, limit)
            self.monitor.arm(judge)
            t0 = time.monotonic()
            while judge.end_reason is None:
                time.sleep(POLL_S)
                self._check_alive(launch, recorder, t0)
                bar.update_to(judge.progress())
            live_reason = judge.end_reason
        finally:
            bar.close()
            self.monitor.disarm()
            # Recorder first: the bag then ends with the attempt, and is closed before the nodes go.
            for proc in (recorder, launch):
                if proc is not None:
                    proc.stop()
                    self._procs.remove(proc)
        if not os.path.isfile(bag):
            raise RosModeError("rosbag did not write %s (log: %s)" % (bag, recorder.log_tail(800)))
        return score_bag(bag, plan.laps, limit, seed=seed, start_s=start_s, startup_timeout=STARTUP_TIMEOUT_S,
                         end_reason=live_reason)

    # -- helpers -------------------------------------------------------------------------------
    def _start(self, name: str, argv: List[str], log_name: str) -> ManagedProcess:
        proc = ManagedProcess(name, argv, self.env, log_path=os.path.join(self.plan.out_dir, log_name))
        self._procs.append(proc)
        return proc

    def _reset_params(self, start_s: float, seed: int) -> None:
        # A previous attempt's nodes wrote their whole config back to the parameter server: start clean.
        for ns in NODE_NAMESPACES:
            if rospy.has_param(ns):
                rospy.delete_param(ns)
        rospy.set_param("/simulator/start_s", float(start_s))
        rospy.set_param("/simulator/seed", int(seed))
        if self.plan.speed > DEFAULT_SPEED_LIMIT:
            # The launch file sets the speed only; above the default limit the controller would reject it.
            rospy.set_param("/vehicle_controller/speed_limit", float(self.plan.speed))

    def _wait_recorder(self, recorder: ManagedProcess, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if recorder.poll() is not None:
                raise RosModeError("rosbag record exited with code %s: %s" % (recorder.poll(), recorder.log_tail(800)))
            _, subs, _ = self._master_api.getSystemState()
            if any(topic == "/sim/truth" and RECORDER in nodes for topic, nodes in subs):
                return
            time.sleep(POLL_S)
        raise RosModeError("rosbag record did not subscribe /sim/truth within %.0f s" % timeout)

    def _check_alive(self, launch: ManagedProcess, recorder: ManagedProcess, t0: float) -> None:
        assert self.monitor is not None
        if launch.poll() is not None:
            raise RosModeError("roslaunch exited with code %s during the attempt; its log ends:\n%s"
                               % (launch.poll(), launch.log_tail()))
        if recorder.poll() is not None:
            raise RosModeError("rosbag record exited with code %s: %s" % (recorder.poll(), recorder.log_tail(800)))
        if self.monitor.error:
            raise RosModeError(self.monitor.error)
        now = time.monotonic()
        if self.monitor.count == 0 and now - t0 > STARTUP_TIMEOUT_S:
            raise RosModeError("no sim/truth within %.0f s of roslaunch; its log ends:\n%s"
                               % (STARTUP_TIMEOUT_S, launch.log_tail()))
        if self.monitor.last_wall is not None and now - self.monitor.last_wall > TRUTH_SILENCE_S:
            raise RosModeError("sim/truth stopped for %.0f s: the simulator hung" % TRUTH_SILENCE_S)


def run_ros_trial(plan: RosTrialPlan, quiet: bool = False) -> RosTrialResult:
    """Run ``plan`` (from :func:`lane_following.evaluation.ros_trial.plan_from_args`); see the module docstring.

    Raises:
        RosModeError: a process failed, nothing was published, or the bag is unusable.
        KeyboardInterrupt: Ctrl-C or SIGTERM (every process started is stopped first).
    """
    return RosTrialRunner(plan, quiet=quiet).run()
