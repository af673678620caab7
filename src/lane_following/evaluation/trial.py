"""The paper's trial (section VIII), stepped in lock-step without ROS.

A trial is 5 consecutive laps on one lane of a course (outer at 2.0 m/s, inner at 1.5 m/s by default,
as in the paper).  The same core modules the nodes wrap are chained here: simulator camera ->
:class:`~lane_following.preprocess.Preprocessor` -> detector -> :class:`VehicleControllerCore` -> simulator
DBW interface.  Each frame's estimate reaches the controller only after the frame's processing time
(measured on this machine, or a fixed ``latency_ms``), and frames that arrive while the detector is still busy
are dropped (the nodes take the newest frame only), so a slow detector steers late and less often exactly as it
would on the car; so are the frames that come too soon for an asynchronous detector's ``inference_rate_hz``
cap (on simulation time).  The controller's 50 Hz heartbeat runs in between.  An attempt ends at a lane
departure (any wheel over a lane boundary), a stop, or the time limit, judged by the same
:class:`~lane_following.evaluation.attempt.AttemptJudge` as a ROS-mode trial; ``attempts`` retries with a new
start point and seed, and the number needed is the paper's Table I entry.

Deterministic for a seed when ``latency_ms`` is fixed; with measured latency the timing noise of the
machine enters through the delays only.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Dict, List, Mapping, Optional, Tuple

import numpy as np

from lane_following.control.controller import Event, VehicleControllerConfig, VehicleControllerCore
from lane_following.detectors.base import LaneDetector, LaneEstimate, create
from lane_following.evaluation.attempt import (
    LOCKSTEP_STARTUP_TIMEOUT_S,
    AttemptJudge,
    TrialError,
    TruthSample,
    time_limit_s,
)
from lane_following.geometry import CameraGeometry
from lane_following.lane_model import LaneModelEstimator, lane_model_configs
from lane_following.preprocess import PreprocessConfig, Preprocessor, roi_bounds
from lane_following.ratelimit import RateLimiter
from lane_following.sim.world import SimulatorConfig, Simulator, make_course

DEFAULT_SPEED = {"outer": 2.0, "inner": 1.5}  # m/s, the paper's trial speeds
OTHER_LANE_SPEED = 1.5  # m/s on the lanes of other courses (forward, reverse, lane): the paper's slower speed
OPEN_ROUTE_END_MARGIN_M = 0.5  # m: an open route is completed this close to its end
PHYSICS_DT = 0.01  # s: simulation step (the controller's timer runs on it)
# The columns of ``Attempt.signals["lane_model"]`` (one row per frame with a lane model): the simulator's truth
# at the frame's capture and the lane model of that frame (status: LaneModelStatus value).
MODEL_SIGNAL_COLUMNS = ("t", "s", "true_offset_m", "true_heading_rad", "true_curvature", "offset_m", "heading_rad",
                        "curvature", "width_m", "status")

@dataclass(frozen=True)
class Attempt:
    """One attempt at the laps.

    Attributes:
        seed: the simulator/conditions seed used.
        start_s: arc length where the attempt started (m).
        completed: all laps done without departure or stop.
        end_reason: "completed", "departure", "stopped", "timeout".
        end_detail: where and how it ended (s along the lane, wheel offsets, heading error).
        laps_completed, lap_times_s: laps timed across the start line (none on an open route).
        route: "loop" (laps) or "open" (from the start to the end of the road).
        distance_m: distance driven.
        completion: fraction done of the laps (loop) or of the route from the start point (open), 0..1.
        duration_s: simulated time.
        mean_abs_cte_m, max_abs_cte_m: cross-track error of the rear axle.
        departures: lane departures (0 or 1: the first ends the attempt).
        top_speed_mps: highest speed reached.
        frame_ms: per-frame processing time (preprocess + detect) samples, ms.
        status_counts: LaneStatus name -> frames.
        signals: time series for comfort metrics and plots (t, speed, yaw rate, cte; IMU/GPS samples).
        speed_mps: the set speed of this attempt (m/s; lower than the trial's after ``--reduce-speed``).
    """

    seed: int
    start_s: float
    completed: bool
    end_reason: str
    laps_completed: int
    lap_times_s: Tuple[float, ...]
    duration_s: float
    mean_abs_cte_m: float
    max_abs_cte_m: float
    departures: int
    top_speed_mps: float
    frame_ms: Tuple[float, ...] = field(repr=False)
    end_detail: str = ""
    route: str = "loop"
    distance_m: float = 0.0
    completion: float = 0.0
    status_counts: Dict[str, int] = field(default_factory=dict)
    model_counts: Dict[str, int] = field(default_factory=dict)
    signals: Dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)
    speed_mps: float = 0.0


@dataclass(frozen=True)
class TrialResult:
    """The paper's trial outcome: attempts needed and the successful (or last) attempt's metrics."""

    algorithm: str
    lane: str
    speed: float
    laps: int
    course: str
    conditions: Tuple[str, ...]
    attempts: int
    completed: bool
    attempt_results: Tuple[Attempt, ...] = field(repr=False)
    comfort: Dict[str, Any] = field(default_factory=dict)

    @property
    def final(self) -> Attempt:
        return self.attempt_results[-1]

    @property
    def final_speed(self) -> float:
        """The set speed of the last attempt (m/s): the one that succeeded, if any (``speed`` is the first's)."""
        return self.final.speed_mps or self.speed

    def to_dict(self) -> Dict[str, Any]:
        a = self.final
        frame_ms = np.asarray([m for r in self.attempt_results for m in r.frame_ms], float)
        return {
            "algorithm": self.algorithm, "lane": self.lane, "speed": self.speed, "laps": self.laps,
            "course": self.course, "conditions": list(self.conditions),
            "attempts": self.attempts, "completed": self.completed, "final_speed": self.final_speed,
            "laps_completed": a.laps_completed, "lap_times_s": [round(x, 3) for x in a.lap_times_s],
            "mean_lap_time_s": (round(float(np.mean(a.lap_times_s)), 3) if a.lap_times_s else None),
            "end_reason": a.end_reason, "departures": sum(r.departures for r in self.attempt_results),
            "route": a.route, "distance_m": round(a.distance_m, 2), "completion": round(a.completion, 4),
            "mean_abs_cte_m": round(a.mean_abs_cte_m, 4), "max_abs_cte_m": round(a.max_abs_cte_m, 4),
            "top_speed_mps": round(a.top_speed_mps, 3), "duration_s": round(a.duration_s, 2),
            "frame_ms_p50": _pct(frame_ms, 50), "frame_ms_p99": _pct(frame_ms, 99),
            "status_counts": dict(a.status_counts), "lane_model_counts": dict(a.model_counts),
            "attempt_log": [{"seed": r.seed, "speed": r.speed_mps, "start_s": round(r.start_s, 2),
                             "end_reason": r.end_reason,
                             "end_detail": r.end_detail,
                             "laps_completed": r.laps_completed, "completion": round(r.completion, 4),
                             "duration_s": round(r.duration_s, 2)}
                            for r in self.attempt_results],
            "comfort": self.comfort,
        }


def _pct(values: np.ndarray, q: float) -> Optional[float]:
    return round(float(np.percentile(values, q)), 3) if values.size else None


@dataclass(frozen=True)
class TrialSetup:
    """Everything that defines a trial besides the algorithm's own parameters."""

    algorithm: str
    lane: str = "outer"
    laps: int = 5
    speed: Optional[float] = None  # m/s; None = DEFAULT_SPEED[lane] (OTHER_LANE_SPEED on other lanes)
    course: str = "lot_h_replica"
    conditions: Tuple[str, ...] = ()
    attempts: int = 5
    seed: int = 0
    latency_ms: Optional[float] = None  # None = measured processing time of each frame
    distance_m: Optional[float] = None  # m: a short trial, completed after this distance (before the laps)
    time_limit_factor: float = 2.0  # time limit = factor * laps * lap length (open: route left) / speed + 20 s
    record_signals: bool = True
    # Paper Table I: "in cases where an algorithm failed to complete all five laps, it was re-run at reduced
    # speed, as necessary": each failed attempt lowers the next one's speed by this much, not below min_speed.
    reduce_speed_step: float = 0.0  # m/s, 0 = every attempt at the same speed
    min_speed: float = 0.5  # m/s, the floor of the reduced speed
    tracker: Optional[bool] = None  # None = the preset's lane_detector.lane_model.tracker (cfg default false)
    steering_law: Optional[str] = None  # None = the preset's vehicle_controller.steering_law (default paper)
    # m past the lane's start line where the FIRST attempt starts, from rest; None = the preset's
    # simulator.start_s (cfg default 0); on a closed lane taken modulo its length.  Retries start at random.
    start_s: Optional[float] = None
    # The row this trial belongs to in a study's tables ("" = the algorithm): a study that runs the grid with
    # several presets side by side (``lanefollow study --preset course beyond``) names its rows "dbscan [beyond]".
    label: str = ""

    def row(self) -> str:
        return self.label or self.algorithm

    def lane_speed(self) -> float:
        return float(DEFAULT_SPEED.get(self.lane, OTHER_LANE_SPEED) if self.speed is None else self.speed)


def run_trial(setup: TrialSetup, preset: Optional[Mapping[str, Any]] = None,
              detector_factory: Optional[Callable[[], LaneDetector]] = None,
              course: Any = None, progress: Optional[Callable[[float], None]] = None) -> TrialResult:
    """Run up to ``setup.attempts`` attempts until one completes ``setup.laps`` laps (on an open route: until
    one reaches the end of the road; ``laps`` is not used there).

    Args:
        setup: the trial.
        preset: parameter sections named after the nodes, ``preprocessor``, ``lane_detector``,
            ``vehicle_controller``, ``simulator`` (keys = the respective cfg names): the same per-algorithm
            YAML preset (``config/presets/<setting>/<algorithm>.yaml``, :func:`lane_following.presets.load_preset`)
            that the launch files load; an unknown key raises :class:`~lane_following.params.ConfigError`.
        detector_factory: build the detector (tests inject one); default: the registry's ``setup.algorithm``.
        course: a ready course object (else built from ``setup.course``).
        progress: called with the fraction done (0..1) of the current attempt, now and then.
    """
    if setup.laps < 1 or setup.attempts < 1:
        raise TrialError("laps and attempts must be >= 1")
    if not (math.isfinite(setup.reduce_speed_step) and setup.reduce_speed_step >= 0.0
            and math.isfinite(setup.min_speed) and setup.min_speed > 0.0):
        raise TrialError("reduce_speed_step must be >= 0 and min_speed > 0 m/s, got %r, %r"
                         % (setup.reduce_speed_step, setup.min_speed))
    preset = dict(preset or {})
    speed = setup.lane_speed()
    if not (math.isfinite(speed) and speed > 0):
        raise TrialError("speed must be > 0, got %r" % speed)
    sim_cfg = SimulatorConfig.from_mapping(dict(preset.get("simulator", {}), lane=setup.lane, course=setup.course),
                                           strict=True)
    if course is None:
        course = make_course(setup.course, seed=setup.seed)
    if setup.lane not in course.lanes:
        raise TrialError("course %r has no lane %r (lanes: %s)"
                         % (getattr(course, "name", setup.course), setup.lane, ", ".join(sorted(course.lanes))))
    lane_len = course.lanes[setup.lane].length_m
    is_open = not course.lanes[setup.lane].closed
    first_start = float(sim_cfg.start_s if setup.start_s is None else setup.start_s)
    if not (math.isfinite(first_start) and first_start >= 0.0):
        raise TrialError("start_s must be a finite distance >= 0 m, got %r" % (setup.start_s,))
    if is_open and first_start >= lane_len - OPEN_ROUTE_END_MARGIN_M:
        raise TrialError("start_s %.2f m is beyond the end of the open route %r (%.2f m)"
                         % (first_start, setup.lane, lane_len))
    if not is_open:
        first_start = float(math.fmod(first_start, lane_len))
    pre_cfg = PreprocessConfig.from_mapping(preset.get("preprocessor", {}), strict=True)
    ctrl_values = dict(preset.get("vehicle_controller", {}))
    if setup.steering_law is not None:
        ctrl_values["steering_law"] = setup.steering_law
    lm_values = dict((preset.get("lane_detector") or {}).get("lane_model") or {})
    if setup.tracker is not None:
        lm_values["tracker"] = bool(setup.tracker)
    geo_cfg, lm_cfg = lane_model_configs(lm_values)
    ctrl_values.update(drive_on=True, speed=speed, speed_limit=max(speed, float(ctrl_values.get("speed_limit", 0.0))))
    ctrl_cfg = VehicleControllerConfig.from_mapping(ctrl_values, strict=True)
    if detector_factory is None:
        det_values = {k: v for k, v in (preset.get("lane_detector") or {}).items() if k != "lane_model"}

        def detector_factory() -> LaneDetector:
            return create(setup.algorithm, det_values)

    rng = np.random.default_rng(setup.seed)
    attempts: List[Attempt] = []
    attempt_speed = speed
    for k in range(setup.attempts):
        if k > 0 and setup.reduce_speed_step > 0.0:
            attempt_speed = max(min(setup.min_speed, speed), attempt_speed - setup.reduce_speed_step)
        # Each attempt starts somewhere else on the lane with its own noise: a retry on the real course
        # also started wherever the car was (on an open route, in its first half).
        start_s = first_start if k == 0 else float(rng.uniform(0.0, 0.5 * lane_len if is_open else lane_len))
        seed = setup.seed + 1000 * k
        sim = Simulator(course, lane=setup.lane, conditions=setup.conditions, seed=seed,
                        config=replace(sim_cfg, seed=seed))
        sim.reset(course.start.get(setup.lane, 0.0) + start_s)
        # The lane detector node's geometry: the cfg's mounting, the intrinsics of the simulator's camera_info.
        geometry = geo_cfg.geometry(geo_cfg.robot_file_values())
        if geo_cfg.use_camera_info:
            info = sim.camera_info()
            geometry = geometry.with_camera_info(info["K"], info["width"], info["height"])
        cfg_k = replace(ctrl_cfg, speed=attempt_speed)
        detector = detector_factory()
        info = sim.camera_info()
        x0, y0, x1, y1 = roi_bounds(int(info["height"]), int(info["width"]), pre_cfg)
        if hasattr(detector, "set_camera"):  # a metric detector: the lane model's camera and the ROI's origin
            detector.set_camera(geometry, origin=(float(x0), float(y0)),
                                frame_size=(int(info["width"]), int(info["height"])))
        if hasattr(detector, "warmup"):
            # As the lane detector node does before it subscribes: the model's load and first-call costs (DeepLSD
            # times its network layouts on the first frame of a size) are not charged to the first frame.
            detector.warmup((y1 - y0, x1 - x0))
        attempt = _run_attempt(setup, sim, Preprocessor(pre_cfg), detector,
                               VehicleControllerCore(replace(cfg_k, drive_on=False)), cfg_k,
                               lane_len, attempt_speed, seed, start_s, progress,
                               LaneModelEstimator(lm_cfg), geometry, pre_cfg)
        attempts.append(replace(attempt, speed_mps=attempt_speed))
        if attempt.completed:
            break
    comfort = _comfort(attempts[-1], attempt_speed) if setup.record_signals else {}
    return TrialResult(setup.algorithm, setup.lane, speed, setup.laps, setup.course, tuple(setup.conditions),
                       len(attempts), attempts[-1].completed, tuple(attempts), comfort)


def default_lane(course: Any) -> str:
    """``outer`` where the course has one (Lot H, the loops), else its first lane."""
    return "outer" if "outer" in course.lanes else next(iter(course.lanes))


def _apply(sim: Simulator, cmd: Any) -> None:
    if cmd.mode == "twist":
        sim.apply_twist(cmd.speed_mps, cmd.yaw_rate_radps)
    else:
        # The same fields the node publishes (UlcCmd), jerk limits included: a stop is as quick here as on ROS.
        sim.apply_steering_cmd(cmd.steering_wheel_angle_rad, cmd.steering_wheel_velocity_radps, cmd.enable)
        ulc = cmd.ulc_cmd()
        sim.apply_ulc_cmd(ulc.linear_velocity, ulc.linear_accel, ulc.linear_decel, enable_pedals=ulc.enable_pedals,
                          jerk_limit_throttle=ulc.jerk_limit_throttle, jerk_limit_brake=ulc.jerk_limit_brake)


def _run_attempt(setup: TrialSetup, sim: Simulator, pre: Preprocessor, det: LaneDetector,
                 ctrl: VehicleControllerCore, ctrl_cfg: VehicleControllerConfig, lane_len: float,
                 speed: float, seed: int, start_s: float,
                 progress: Optional[Callable[[float], None]], lane_model: LaneModelEstimator,
                 geometry: CameraGeometry, pre_cfg: PreprocessConfig) -> Attempt:
    for ev in ctrl.set_config(ctrl_cfg):  # drive_on: false -> true, as from rqt_reconfigure
        if ev is Event.ENABLE:
            sim.enable()
    is_open = not sim.lane.closed
    route_end = lane_len - OPEN_ROUTE_END_MARGIN_M if is_open else None
    s_first = sim.truth.s
    # An open route's time limit counts the road left from the start point as one lap.
    limit = time_limit_s(1, max(lane_len - s_first, 1.0), speed, setup.time_limit_factor) if is_open else \
        time_limit_s(setup.laps, lane_len, speed, setup.time_limit_factor)
    judge = AttemptJudge(setup.laps, limit,
                         startup_timeout=LOCKSTEP_STARTUP_TIMEOUT_S, route_end_m=route_end, distance_m=setup.distance_m)
    pending: List[Tuple[float, float, LaneEstimate, Any]] = []  # (arrival, capture stamp, estimate, lane model)
    odo = None  # type: Optional[Tuple[float, float]]  # odometer (m) and yaw (rad) at the previous frame
    model_counts: Dict[str, int] = {}
    frame_ms: List[float] = []
    status_counts: Dict[str, int] = {}
    rec_t: List[float] = []
    rec_v: List[float] = []
    rec_cte: List[float] = []
    rec_wz_true: List[float] = []
    imu_t: List[float] = []
    imu_wz: List[float] = []
    gps: List[Tuple[float, float, float]] = []
    # per lane-model frame: MODEL_SIGNAL_COLUMNS
    rec_model: List[Tuple[float, ...]] = []
    abs_cte_sum, n_cte, top_speed = 0.0, 0, 0.0
    end_reason: Optional[str] = None
    next_timer = 0.0
    busy_until = 0.0  # s: the detector is processing a frame until then
    # The asynchronous node's cap on inference starts (DeepLSD's inference_rate_hz; 0 or absent = none).
    cap = RateLimiter(float(getattr(det.config, "inference_rate_hz", 0.0)))
    dropped = 0  # frames that came while the detector was busy
    last_progress = -1.0
    truth = sim.truth
    while end_reason is None:
        t = sim.t
        if sim.frame_due:
            frame = sim.render()
        else:
            frame = None
        if frame is not None and t + 1e-9 >= busy_until and cap.ready(t):
            # The node takes the newest frame only (queue_size=1 / the async worker): a frame that comes while
            # the previous one is still being processed (or too soon for the inference cap) is dropped, as on
            # the car.
            cap.start(t)
            t0 = time.perf_counter()
            # The lane model (and, with the tracker, the lane centre the controller sees), moved on by the
            # odometry since the previous frame, as the lane detector node does: with the tracker, before the
            # detector runs, so that a guided detector searches around the tracker's prediction.
            now_odo = (sim.truth.distance, sim.truth.yaw)
            ds, dyaw = (0.0, 0.0) if odo is None else (
                now_odo[0] - odo[0], (now_odo[1] - odo[1] + math.pi) % (2.0 * math.pi) - math.pi)
            odo = now_odo
            ds, dyaw = lane_model.prepare(det, ds, dyaw)
            det_input = pre.crop_gray(frame) if det.INPUT == "gray" else pre.process(frame).image
            est = det.detect(det_input).estimate
            model = None
            if lane_model.config.tracker or ctrl_cfg.steering_law != "paper":
                # (the paper's configuration skips it: its trials and their charged frame times stay as they were)
                x0, y0, _, _ = roi_bounds(frame.shape[0], frame.shape[1], pre_cfg)
                model, est = lane_model.process(est, geometry, (float(x0), float(y0)), ds, dyaw)
                model_counts[model.status.name] = model_counts.get(model.status.name, 0) + 1
                if setup.record_signals:
                    tr = sim.truth
                    rec_model.append((t, tr.s, tr.cte, tr.heading_error, tr.curvature, model.lateral_offset_m,
                                      model.heading_error_rad, model.curvature, model.lane_width_m,
                                      float(int(model.status))))
            ms = (time.perf_counter() - t0) * 1000.0
            frame_ms.append(ms)
            status_counts[est.status.name] = status_counts.get(est.status.name, 0) + 1
            lat = (ms if setup.latency_ms is None else setup.latency_ms) / 1000.0
            pending.append((t + lat, t, est, model))
            busy_until = t + lat
        elif frame is not None:
            dropped += 1
        while pending and pending[0][0] <= t + 1e-9:
            _, stamp, est, model = pending.pop(0)
            _apply(sim, ctrl.on_lane_center(est, stamp=stamp, now=t, model=model))
        if t >= next_timer - 1e-9:
            cmd = ctrl.on_timer(t)
            if cmd is not None:
                _apply(sim, cmd)
            next_timer += ctrl.timer_period
        truth = sim.step(PHYSICS_DT)
        st = sim.state
        abs_cte_sum += abs(truth.cte)
        n_cte += 1
        top_speed = max(top_speed, st.speed)
        if setup.record_signals:
            rec_t.append(truth.t)
            rec_v.append(st.speed)
            rec_cte.append(truth.cte)
            rec_wz_true.append(sim.vehicle.yaw_rate)
            for s in sim.imu():
                imu_t.append(s.t)
                imu_wz.append(s.angular_velocity_z)
            for g in sim.gps():
                gps.append((g.t, g.latitude, g.longitude))
        end_reason = judge.update(TruthSample.from_state(truth, st.speed))
        if progress is not None and end_reason is None:
            frac = judge.progress() if is_open or setup.distance_m else \
                min(1.0, truth.progress / (setup.laps * lane_len))
            if frac - last_progress >= 0.01:
                last_progress = frac
                progress(frac)
    signals: Dict[str, np.ndarray] = {}
    if setup.record_signals:
        signals = {"t": np.asarray(rec_t), "speed": np.asarray(rec_v), "cte": np.asarray(rec_cte),
                   "yaw_rate_true": np.asarray(rec_wz_true), "imu_t": np.asarray(imu_t),
                   "imu_wz": np.asarray(imu_wz), "gps": np.asarray(gps).reshape(-1, 3),
                   "lane_model": np.asarray(rec_model, float).reshape(-1, len(MODEL_SIGNAL_COLUMNS))}
    wheels = ", ".join("%s %+.2f" % (n, o) for n, o in zip(("RL", "RR", "FL", "FR"), truth.wheel_offsets))
    end_detail = "t %.1f s, s %.1f m, cte %+.2f m, heading error %+.1f deg, wheel offsets (m, + left) %s" % (
        truth.t, truth.s, truth.cte, math.degrees(truth.heading_error), wheels)
    if setup.distance_m:
        completion = min(1.0, float(truth.distance) / setup.distance_m)
    elif is_open:
        completion = min(1.0, max(0.0, (truth.s - s_first) / max(route_end - s_first, 1e-9)))
    else:
        completion = 1.0 if end_reason == "completed" else min(1.0, (truth.laps + truth.lap_fraction) / setup.laps)
    return Attempt(seed=seed, start_s=start_s, completed=end_reason == "completed", end_reason=end_reason,
                   end_detail=end_detail, route="open" if is_open else "loop", distance_m=float(truth.distance),
                   completion=float(completion),
                   laps_completed=int(truth.laps), lap_times_s=tuple(float(x) for x in truth.lap_times),
                   duration_s=float(truth.t), mean_abs_cte_m=abs_cte_sum / max(1, n_cte),
                   max_abs_cte_m=float(truth.max_abs_cte), departures=int(truth.departures),
                   top_speed_mps=float(top_speed), frame_ms=tuple(frame_ms),
                   status_counts=dict(status_counts, DROPPED=dropped) if dropped else status_counts,
                   model_counts=model_counts,
                   signals=signals)


def _comfort(attempt: Attempt, speed: float) -> Dict[str, Any]:
    """The paper's comfort metrics on the simulated IMU and GPS, computed as for the real bags."""
    sig = attempt.signals
    if not sig or sig["imu_t"].size < 100 or sig["gps"].shape[0] < 10:
        return {}
    from lane_following.evaluation import comfort
    from lane_following.evaluation.signals import speed_from_fixes

    gps = sig["gps"]
    t_v, v = speed_from_fixes(gps[:, 0], gps[:, 1], gps[:, 2])  # paper eq. 2, as on the real car
    report = comfort.analyze_signals(sig["imu_t"], sig["imu_wz"], t_v, v, target_speed=speed,
                                     name="%s trial" % attempt.end_reason)
    return report.to_dict()


def trial_summary_row(result: TrialResult) -> Dict[str, Any]:
    """The columns of the summary table printed by ``lanefollow trial`` / ``demo``."""
    d = result.to_dict()
    c = d.get("comfort") or {}
    return {"algorithm": d["algorithm"], "lane": d["lane"], "speed": d["speed"], "attempts": d["attempts"],
            "final_speed": d["final_speed"],
            "completed": d["completed"], "laps": d["laps_completed"], "mean_lap_s": d["mean_lap_time_s"],
            "mean_cte_m": d["mean_abs_cte_m"], "max_cte_m": d["max_abs_cte_m"], "frame_ms_p50": d["frame_ms_p50"],
            "frame_ms_p99": d["frame_ms_p99"], "yaw_rate_std": c.get("yaw_rate_std"),
            "yaw_rate_deriv_rms": c.get("yaw_rate_deriv_rms"),
            "speed_std": c.get("speed_std")}


def as_jsonable(obj: Any) -> Any:
    """dataclasses / numpy -> plain JSON types."""
    if hasattr(obj, "__dataclass_fields__"):
        return as_jsonable(asdict(obj))
    if isinstance(obj, dict):
        return {str(k): as_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    return obj

