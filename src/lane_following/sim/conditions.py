"""Driving conditions for the simulator: the adverse conditions of Lot H, seeded and selectable by name.

The paper's course "simulates real-world adverse conditions such as potholes, sharp curves, faded and narrow
lane markings, cracks, and extraneous lines ... tree shadows, sun glare, and puddles" (section III-A), and
its runs spanned "varying weather conditions (sunny to cloudy), showcasing the adaptability of each
algorithm" (section VIII).  The lighting families of ``lane_following.synth`` (issue 11: the light a fixed
white threshold cannot serve) have conditions of the same names here: ``overcast``, ``bright_concrete``,
``dark_asphalt``, ``wet_glare``, ``hard_shadows``, ``night``; the synthetic family ``worn_paint`` is
``faded_paint`` here.  :data:`CONDITIONS` names them all; :class:`ConditionModel` applies a selection:

- static effects are baked once into the top-down texture (:meth:`ConditionModel.ground_map`): faded paint,
  puddles (bright specular sky reflections with a dark wet rim), potholes, tree shadows, hard shadow bands;
- image-space effects run per frame (:meth:`ConditionModel.apply`), each well under a millisecond on a
  640x480 frame: exposure (sunny / cloudy / overcast / bright concrete / dark asphalt / wet / time-varying
  light) as one per-channel look-up table, sun glare (a cached additive veil + bloom + flare ghosts, scaled
  by how directly the lane heads into the sun), specular reflections on a wet road (cached, they move with
  the camera), headlights at night (a cached light map), blur, sensor noise (offsets into a cached noise bank);
- potholes also jolt the camera (:meth:`ConditionModel.jolt`, pitch and roll from a damped response to each
  wheel dropping into a hole).

Everything is deterministic for a seed: per-frame randomness is derived from ``(seed, t_s)``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

import cv2
import numpy as np

from lane_following.sim import paint
from lane_following.sim.course import GroundMap
from lane_following.sim.geometry import Lane

WHEELBASE_M = 1.75  # ACTor (Gazelle-Sim robot file)
POTHOLE_SPACING_M = 30.0  # m of lane per pothole (one per cell, at a seeded position)
POTHOLE_TRACK_M = 0.75  # m, lateral offset of a wheel track from the lane centre
POTHOLE_PITCH_RAD = 0.035  # peak pitch jolt of a wheel dropping into a pothole (about 2 deg)
POTHOLE_ROLL_RAD = 0.02  # peak roll jolt (about 1.1 deg)
JOLT_DECAY_M = 0.8  # m, decay length of the suspension response
JOLT_WAVELENGTH_M = 1.3  # m, oscillation wavelength (about 1.5 Hz at 2 m/s)
NOISE_SIGMA = 6.0  # grey levels, sensor noise
BLUR_SIGMA_PX = 1.3  # px, Gaussian blur
SKY_REFLECTION_BGR = (222.0, 208.0, 192.0)


class ConditionError(ValueError):
    """An unknown condition name or malformed input to a condition."""


@dataclasses.dataclass(frozen=True)
class ConditionSpec:
    """One named condition.

    Attributes:
        name: the name used to select it.
        stages: where it acts: ``'ground'`` (baked texture), ``'image'`` (per frame), ``'jolt'`` (camera).
        description: what it models.
    """

    name: str
    stages: Tuple[str, ...]
    description: str


CONDITIONS: Dict[str, ConditionSpec] = {spec.name: spec for spec in (
    ConditionSpec("clear", (), "no effect (the plain course)"),
    ConditionSpec("sunny", ("image",), "bright exposure: gain 1.25, warm tint, clipped highlights"),
    ConditionSpec("cloudy", ("image",), "dull exposure: gain 0.7 with lifted blacks (low contrast), cool tint"),
    ConditionSpec("tree_shadows", ("ground",), "dappled canopy shadows across the lanes (40-55 % light)"),
    ConditionSpec("sun_glare", ("image",), "low sun ahead: veiling glare, bloom and flare ghosts, strongest "
                                           "where the lane heads into the sun"),
    ConditionSpec("puddles", ("ground",), "wet patches reflecting the sky (bright, can pass a white "
                                          "threshold) with a dark wet rim"),
    ConditionSpec("faded_paint", ("ground",), "lane and parking paint worn to 20-75 % of its contrast, with gaps"),
    ConditionSpec("potholes", ("ground", "jolt"), "dark potholes on the wheel tracks (one per 30 m of lane) "
                                                  "and a camera pitch/roll jolt when a wheel drops in"),
    ConditionSpec("sensor_noise", ("image",), "Gaussian sensor noise, sigma 6 grey levels per channel"),
    ConditionSpec("blur", ("image",), "defocus / motion blur, Gaussian sigma 1.3 px"),
    ConditionSpec("varying_light", ("image",), "exposure drifting over time (passing clouds, auto-exposure), "
                                               "gain 0.68-1.32"),
    ConditionSpec("overcast", ("image",), "flat overcast light: contrast cut to 0.3 around grey 130, so paint is "
                                          "only 30-40 grey levels above the road and below a fixed threshold"),
    ConditionSpec("bright_concrete", ("image",), "a light concrete surface: road at grey 175-185, paint 45 "
                                                 "levels above it (a fixed threshold passes the whole road)"),
    ConditionSpec("dark_asphalt", ("image",), "fresh dark asphalt at dusk: everything at 0.5 of its brightness"),
    ConditionSpec("wet_glare", ("image",), "wet road: darker asphalt and dull paint (0.6), and two broad specular "
                                           "reflections of a low sun that saturate the camera"),
    ConditionSpec("hard_shadows", ("ground",), "hard-edged shadow bands across the road (poles, buildings), "
                                               "0.5-2.5 m wide, 35-50 % light"),
    ConditionSpec("night", ("image",), "night: only the headlights light the road, fully up to 3 m ahead and "
                                       "with the square of the distance beyond, 8 % ambient"),
)}

# Exposure look-up curves of the lighting conditions: out = gain * in + offset (before the global gain).
_EXPOSURE = {"overcast": (0.3, 91.0), "bright_concrete": (0.35, 148.0), "dark_asphalt": (0.5, 0.0),
             "wet_glare": (0.6, 0.0)}


def parse_condition_names(names: Union[str, Sequence[str], None]) -> Tuple[str, ...]:
    """Normalise a selection: a sequence of names or a comma-separated string; ``'clear'`` and duplicates
    dropped, order kept.

    Raises:
        ConditionError: an unknown name.
    """
    if names is None:
        return ()
    if isinstance(names, str):
        items = [n.strip() for n in names.split(",") if n.strip()]
    else:
        items = []
        for n in names:
            if not isinstance(n, str):
                raise ConditionError("condition names must be strings, got %r" % (n,))
            items.append(n.strip())
    out: List[str] = []
    for n in items:
        if n not in CONDITIONS:
            raise ConditionError("unknown condition %r (known: %s)" % (n, ", ".join(sorted(CONDITIONS))))
        if n != "clear" and n not in out:
            out.append(n)
    return tuple(out)


def _check_frame(frame: np.ndarray) -> None:
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise ConditionError("frame must be an (H, W, 3) uint8 BGR array, got %s %s"
                             % (getattr(frame, "dtype", type(frame)), getattr(frame, "shape", "")))


def _finite(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(float(v)):
        raise ConditionError("%s must be a finite number, got %r" % (name, v))
    return float(v)


class ConditionModel:
    """A seeded selection of conditions.

    Args:
        names: condition names (see :data:`CONDITIONS`), a sequence or a comma-separated string.
        seed: seed of every random choice (placements, glare position, per-frame noise).
        lane: the lane being driven, if known: makes glare depend on the lane heading at ``s_m`` and the
            pothole jolts wrap with the lap (pass the same lane(s) to :meth:`ground_map` so drawn potholes
            and jolts coincide).

    Raises:
        ConditionError: an unknown name.
    """

    def __init__(self, names: Union[str, Sequence[str], None] = (), seed: int = 0,
                 lane: Optional[Lane] = None) -> None:
        self.names = parse_condition_names(names)
        self.seed = int(seed)
        self.lane = lane
        rng = np.random.default_rng([self.seed, 0x5EED])
        self._sun_azimuth = float(rng.uniform(-math.pi, math.pi))  # world yaw the sun is seen at (rad)
        self._glare_uv = (float(rng.uniform(0.25, 0.75)), float(rng.uniform(-0.12, 0.08)))  # image fractions
        self._light_phase = rng.uniform(0, 2 * math.pi, size=2)
        self._pothole_u = rng.uniform(0.15, 0.85, size=4096)  # position within each 30 m cell
        self._pothole_side = np.where(rng.uniform(size=4096) < 0.5, -1.0, 1.0)  # -1 left, +1 right track
        self._glare: Dict[Tuple[int, int], np.ndarray] = {}
        self._lighting: Dict[str, Dict[Tuple[int, int], np.ndarray]] = {}
        self._noise: Dict[Tuple[int, int], Tuple[np.ndarray, np.ndarray]] = {}
        self._static_lut = self._tone_lut(1.0)

    # ------------------------------------------------------------------ queries

    def reset(self) -> None:
        """Nothing to reset: every per-frame random choice is derived from ``(seed, t_s)``, so a simulator
        restarting at t = 0 sees the same conditions again."""

    def has(self, name: str) -> bool:
        return name in self.names

    @property
    def ground_names(self) -> Tuple[str, ...]:
        return tuple(n for n in self.names if "ground" in CONDITIONS[n].stages)

    @property
    def image_names(self) -> Tuple[str, ...]:
        return tuple(n for n in self.names if "image" in CONDITIONS[n].stages)

    def __repr__(self) -> str:
        return "ConditionModel(%r, seed=%d)" % (list(self.names), self.seed)

    # ------------------------------------------------------------------ potholes

    def potholes(self, length_m: Optional[float] = None, s_max_m: float = 1000.0) -> List[Tuple[float, float]]:
        """Pothole positions along a lane: ``[(s_m, side)]``, side ``+1`` = right wheel track, ``-1`` left.

        One pothole per :data:`POTHOLE_SPACING_M` cell of arc length, at a seeded position in the cell; on a
        closed lane of ``length_m`` only the cells that fit in the lap, else cells up to ``s_max_m``.
        """
        if not self.has("potholes"):
            return []
        span = float(length_m) if length_m is not None else float(s_max_m)
        cells = min(int(span // POTHOLE_SPACING_M), len(self._pothole_u))
        return [(float((k + self._pothole_u[k]) * POTHOLE_SPACING_M), float(self._pothole_side[k]))
                for k in range(cells)]

    def jolt(self, s_m: float, t_s: float = 0.0) -> Tuple[float, float]:
        """Camera body jolt from potholes at the vehicle's arc length.

        Each wheel dropping into a hole excites a damped oscillation over distance: the front axle (at
        ``s + wheelbase``) pitches the nose down, the rear axle up; the wheel's side rolls the body.

        Args:
            s_m: rear-axle arc length along the lane (m); wrapped by the lane's length when a lane is known.
            t_s: time (s); accepted for interface symmetry, the response is a function of distance.

        Returns:
            ``(pitch_rad, roll_rad)``: pitch positive nose down, roll positive right side down; ``(0, 0)``
            without potholes.
        """
        s = _finite("s_m", s_m)
        _finite("t_s", t_s)
        if not self.has("potholes"):
            return 0.0, 0.0
        length = self.lane.length_m if self.lane is not None and self.lane.closed else None
        if length is not None:
            holes = self.potholes(length)
        else:  # only the cells whose hole can still act on either axle
            k0 = max(0, int((s - 6.0 * JOLT_DECAY_M) // POTHOLE_SPACING_M) - 1)
            k1 = min(len(self._pothole_u) - 1, int((s + WHEELBASE_M) // POTHOLE_SPACING_M) + 1)
            holes = [(float((k + self._pothole_u[k]) * POTHOLE_SPACING_M), float(self._pothole_side[k]))
                     for k in range(k0, k1 + 1)]
        pitch = roll = 0.0
        for s_p, side in holes:
            for offset, sign in ((WHEELBASE_M, 1.0), (0.0, -0.6)):
                d = s + offset - s_p
                if length is not None:
                    d = (d + 0.5 * length) % length - 0.5 * length
                if 0.0 <= d < 6.0 * JOLT_DECAY_M:
                    resp = math.exp(-d / JOLT_DECAY_M) * math.sin(2.0 * math.pi * d / JOLT_WAVELENGTH_M)
                    pitch += sign * POTHOLE_PITCH_RAD * resp
                    roll += side * POTHOLE_ROLL_RAD * resp
        return pitch, roll

    # ------------------------------------------------------------------ ground texture

    def ground_map(self, ground: GroundMap, lanes: Optional[Union[Sequence[Lane], Mapping[str, Lane]]] = None
                   ) -> GroundMap:
        """Bake the static conditions into a copy of the ground texture.

        Args:
            ground: the map.
            lanes: lanes to place puddles, potholes and shadows on (a sequence or a ``Course.lanes`` dict);
                defaults to the model's lane, else placements are spread over the whole map.

        Returns:
            A new :class:`GroundMap` in the same frame (``ground`` itself when no ground condition is on).
        """
        if not self.ground_names:
            return ground
        if isinstance(lanes, Mapping):
            lane_list = list(lanes.values())
        elif lanes is not None:
            lane_list = list(lanes)
        else:
            lane_list = [self.lane] if self.lane is not None else []
        img = np.ascontiguousarray(ground.image).copy()
        rng = np.random.default_rng([self.seed, 0x6A0D])
        ppm = ground.pixels_per_meter
        if self.has("faded_paint"):
            _fade_paint(img, ppm, rng)
        if self.has("puddles"):
            for c in self._places(ground, lane_list, rng, per_m=1.0 / 12.0, lateral=(-1.2, 1.2), default=10):
                _puddle(img, c, ppm, rng)
        if self.has("potholes"):
            for lane in lane_list:
                holes = self.potholes(lane.length_m if lane.closed else None, s_max_m=lane.length_m)
                for s_p, side in holes:
                    x, y, yaw = lane.pose_at(s_p)
                    # Right of the driving direction is (sin yaw, -cos yaw).
                    p = np.array([x + side * POTHOLE_TRACK_M * math.sin(yaw),
                                  y - side * POTHOLE_TRACK_M * math.cos(yaw)])
                    _pothole(img, ground.world_to_pixel(p)[0], ppm, rng)
        if self.has("tree_shadows"):
            for c in self._places(ground, lane_list, rng, per_m=1.0 / 14.0, lateral=(-5.0, 5.0), default=8):
                _tree_shadow(img, c, ppm, rng)
        if self.has("hard_shadows"):
            _hard_shadows(img, ground, lane_list, ppm, np.random.default_rng([self.seed, 0x5A0E]))
        return ground.with_image(img, name=ground.name + "+" + "+".join(self.ground_names))

    @staticmethod
    def _places(ground: GroundMap, lanes: Sequence[Lane], rng: np.random.Generator, per_m: float,
                lateral: Tuple[float, float], default: int) -> List[np.ndarray]:
        """Map-pixel centres: along the lanes (random arc length and lateral offset), else uniform."""
        out = []
        if lanes:
            for lane in lanes:
                for _ in range(max(1, int(round(lane.length_m * per_m)))):
                    x, y, yaw = lane.pose_at(float(rng.uniform(0, lane.length_m)))
                    d = float(rng.uniform(*lateral))
                    p = np.array([x - d * math.sin(yaw), y + d * math.cos(yaw)])
                    out.append(ground.world_to_pixel(p)[0])
        else:
            for _ in range(default):
                out.append(np.array([rng.uniform(0, ground.width), rng.uniform(0, ground.height)]))
        return out

    # ------------------------------------------------------------------ per frame

    def _tone_lut(self, gain: float) -> Optional[np.ndarray]:
        """``(1, 256, 3) uint8`` per-channel LUT for the exposure conditions and a global ``gain``."""
        x = np.arange(256, dtype=np.float64)
        chans = [x.copy(), x.copy(), x.copy()]
        touched = gain != 1.0
        if self.has("sunny"):
            for c, tint in enumerate((0.95, 1.0, 1.06)):
                chans[c] = (chans[c] * 1.25 + 8.0) * tint
            touched = True
        if self.has("cloudy"):
            for c, tint in enumerate((1.05, 1.0, 0.94)):
                chans[c] = (chans[c] * 0.7 + 25.0) * tint
            touched = True
        for name, (k, offset) in _EXPOSURE.items():
            if self.has(name):
                chans = [ch * k + offset for ch in chans]
                touched = True
        if not touched:
            return None
        lut = np.stack([np.clip(ch * gain, 0, 255) for ch in chans], axis=-1)
        return np.round(lut).astype(np.uint8).reshape(1, 256, 3)

    def light_gain(self, t_s: float) -> float:
        """Global exposure gain of ``varying_light`` at time ``t_s`` (1 without it)."""
        if not self.has("varying_light"):
            return 1.0
        p = self._light_phase
        return float(1.0 + 0.22 * math.sin(2 * math.pi * t_s / 11.0 + p[0])
                     + 0.10 * math.sin(2 * math.pi * t_s / 3.1 + p[1]))

    def glare_strength(self, s_m: float) -> float:
        """0-1 scale of the glare at arc length ``s_m``: ``cos(heading - sun azimuth)^2`` when facing the sun
        on a known lane, else 1."""
        if self.lane is None:
            return 1.0
        yaw = float(self.lane.heading_at(s_m))
        c = math.cos(yaw - self._sun_azimuth)
        return c * c if c > 0 else 0.0

    def apply(self, frame: np.ndarray, t_s: float = 0.0, s_m: float = 0.0) -> np.ndarray:
        """Apply the image-space conditions to a camera frame.

        Args:
            frame: ``(H, W, 3) uint8`` BGR; not modified.
            t_s: simulation time (s): drives time-varying light and the per-frame noise pattern.
            s_m: arc length along the lane (m): sun-glare strength on a known lane.

        Returns:
            A new ``(H, W, 3) uint8`` frame, or ``frame`` itself when no image condition is on.

        Raises:
            ConditionError: a malformed frame or non-finite time / arc length.
        """
        _check_frame(frame)
        t = _finite("t_s", t_s)
        s = _finite("s_m", s_m)
        if not self.image_names:
            return frame
        out = frame
        gain = self.light_gain(t)
        lut = self._static_lut if gain == 1.0 else self._tone_lut(gain)
        if lut is not None:
            out = cv2.LUT(out, lut)
        if self.has("night"):
            out = cv2.multiply(out, self._cached("night", out.shape[0], out.shape[1]), scale=1.0 / 255.0)
        if self.has("wet_glare"):
            out = cv2.add(out, self._cached("wet_glare", out.shape[0], out.shape[1]))
        if self.has("sun_glare"):
            k = self.glare_strength(s)
            if k > 1e-3:
                g = self._glare_image(out.shape[0], out.shape[1])
                out = cv2.add(out, g) if k >= 0.999 else cv2.addWeighted(out, 1.0, g, k, 0.0)
        if self.has("blur"):
            out = cv2.GaussianBlur(out, (5, 5), BLUR_SIGMA_PX)
        if self.has("sensor_noise"):
            pos, neg = self._noise_bank(out.shape[0], out.shape[1])
            rng = np.random.default_rng([self.seed, int(round(t * 1000.0)) & 0x7FFFFFFF])
            oy = int(rng.integers(0, pos.shape[0] - out.shape[0] + 1))
            ox = int(rng.integers(0, pos.shape[1] - out.shape[1] + 1))
            h, w = out.shape[:2]
            out = cv2.add(out, pos[oy:oy + h, ox:ox + w])
            out = cv2.subtract(out, neg[oy:oy + h, ox:ox + w], dst=out)
        return out if out is not frame else frame.copy()

    def _cached(self, name: str, h: int, w: int) -> np.ndarray:
        """``(h, w, 3) uint8`` per-size image of a lighting condition: the night light map (255 = full
        light) or the wet road's specular reflections (additive)."""
        key = (h, w)
        cache = self._lighting.setdefault(name, {})
        img = cache.get(key)
        if img is None:
            if name == "night":
                img = _night_light(h, w)
            else:
                img = _specular(h, w, np.random.default_rng([self.seed, 0x3E7]))
            cache[key] = img
        return img

    def _glare_image(self, h: int, w: int) -> np.ndarray:
        key = (h, w)
        g = self._glare.get(key)
        if g is None:
            g = _glare(h, w, self._glare_uv)
            self._glare[key] = g
        return g

    def _noise_bank(self, h: int, w: int) -> Tuple[np.ndarray, np.ndarray]:
        key = (h, w)
        bank = self._noise.get(key)
        if bank is None:
            rng = np.random.default_rng([self.seed, 0x0415E])
            n = rng.normal(0.0, NOISE_SIGMA, size=(h + 61, w + 67, 3))
            bank = (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))
            self._noise[key] = bank
        return bank


# --------------------------------------------------------------------------
# Effect primitives
# --------------------------------------------------------------------------

def _glare(h: int, w: int, uv_frac: Tuple[float, float]) -> np.ndarray:
    """Additive ``(h, w, 3) uint8`` glare: a veil, a bloom around the sun, a horizontal streak, flare ghosts
    along the line through the image centre (warm-white)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    su, sv = uv_frac[0] * w, uv_frac[1] * h
    diag = math.hypot(w, h)
    r2 = ((xx - su) ** 2 + (yy - sv) ** 2) / (diag * diag)
    g = 150.0 * np.exp(-r2 / (2 * 0.07 ** 2)) + 55.0 * np.exp(-r2 / (2 * 0.3 ** 2)) + 18.0
    g += 60.0 * np.exp(-((yy - sv) / (0.012 * diag)) ** 2) * np.exp(-np.abs(xx - su) / (0.35 * w))
    cx, cy = 0.5 * w, 0.5 * h
    for t, rad, amp in ((0.6, 0.035, 40.0), (1.3, 0.06, 28.0), (1.8, 0.02, 45.0)):
        gx, gy = su + t * (cx - su), sv + t * (cy - sv)
        d2 = ((xx - gx) ** 2 + (yy - gy) ** 2) / (diag * diag)
        g += amp * np.exp(-(d2 / (rad * rad)) ** 2)
    base = np.clip(g, 0, 255)
    return cv2.merge([np.clip(base * c, 0, 255).astype(np.uint8) for c in (0.85, 0.95, 1.0)])


def _night_light(h: int, w: int) -> np.ndarray:
    """``(h, w, 3) uint8`` headlight light map (255 = daylight) for the ACTor camera scaled to ``w`` x ``h``."""
    from lane_following.synth import RoadScene, headlight_light

    scene = RoadScene(width=w, height=h, focal_px=440.0 * w / 640.0)
    light = np.round(255.0 * headlight_light(scene)).astype(np.uint8)
    return cv2.merge([light, light, light])


def _specular(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """``(h, w, 3) uint8`` additive specular reflections of a low sun on a wet road: two broad patches in the
    lower half of the frame, bright enough to saturate (warm-white)."""
    yy = np.arange(h, dtype=np.float32)[:, None]
    xx = np.arange(w, dtype=np.float32)[None, :]
    g = np.zeros((h, w), np.float32)
    for _ in range(2):
        gu, gv = rng.uniform(0.2, 0.8) * w, rng.uniform(0.55, 0.85) * h
        sx, sy = rng.uniform(0.1, 0.16) * w, rng.uniform(0.12, 0.22) * h
        g += rng.uniform(200.0, 280.0) * np.exp(-0.5 * ((yy - gv) / sy) ** 2) * np.exp(-0.5 * ((xx - gu) / sx) ** 2)
    return cv2.merge([np.clip(g * c, 0, 255).astype(np.uint8) for c in (0.9, 0.97, 1.0)])


def _hard_shadows(img: np.ndarray, ground: GroundMap, lanes: Sequence[Lane], ppm: float,
                  rng: np.random.Generator) -> None:
    """Hard-edged shadow bands across the lanes, one per 10 m of lane (in place)."""
    centres = []  # (world x, y, band direction)
    for lane in lanes:
        for _ in range(max(1, int(round(lane.length_m / 10.0)))):
            x, y, yaw = lane.pose_at(float(rng.uniform(0, lane.length_m)))
            centres.append((x, y, yaw + math.pi / 2 + math.radians(rng.uniform(-40.0, 40.0))))
    if not lanes:
        for _ in range(8):
            p = ground.pixel_to_world(np.array([[rng.uniform(0, ground.width), rng.uniform(0, ground.height)]]))[0]
            centres.append((float(p[0]), float(p[1]), float(rng.uniform(0, math.pi))))
    mask = np.zeros(img.shape[:2], np.uint8)
    for x, y, ang in centres:
        half_len, half_w = 6.0, 0.5 * rng.uniform(0.5, 2.5)
        u, n = np.array([math.cos(ang), math.sin(ang)]), np.array([-math.sin(ang), math.cos(ang)])
        c = np.array([x, y])
        corners = np.array([c + a * half_len * u + b * half_w * n for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        cv2.fillPoly(mask, [paint.to_cv_points(ground.world_to_pixel(corners))], 255, cv2.LINE_AA, paint.SHIFT)
    light = float(rng.uniform(0.35, 0.5))
    a = mask.astype(np.float32) * np.float32((1.0 - light) / 255.0)
    img[:] = np.clip(img.astype(np.float32) * (1.0 - a)[..., None] + 0.5, 0, 255).astype(np.uint8)


def _fade_paint(img: np.ndarray, ppm: float, rng: np.random.Generator) -> None:
    """Wear every bright marking toward the local asphalt colour (in place).

    Paint is found as pixels clearly brighter than a median-filtered background (computed at a reduced
    resolution, where a 0.6 m median removes 0.1-0.3 m wide lines); the fade amount varies over metres
    (20-75 % of the contrast kept) with fully worn gaps.
    """
    h, w = img.shape[:2]
    f = min(1.0, 12.0 / ppm)  # about 12 px/m for the background estimate
    sw, sh = max(8, int(round(w * f))), max(8, int(round(h * f)))
    small = cv2.resize(img, (sw, sh), interpolation=cv2.INTER_AREA)
    k = max(3, int(round(0.6 * ppm * f)) | 1)
    bg = cv2.resize(cv2.medianBlur(small, k), (w, h), interpolation=cv2.INTER_LINEAR)
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(np.int16)
    gbg = cv2.cvtColor(bg, cv2.COLOR_BGR2GRAY).astype(np.int16)
    excess = gray - gbg
    idx = np.flatnonzero(excess.reshape(-1) > 25)
    if len(idx) == 0:
        return
    alpha = np.clip((excess.reshape(-1)[idx] - 25) / 40.0, 0.0, 1.0).astype(np.float32)
    keep = 0.475 + 0.275 * paint.fractal_noise((h, w), 2.0 * ppm, 2, rng).reshape(-1)[idx]
    gaps = paint.value_noise((h, w), 0.35 * ppm, rng).reshape(-1)[idx] > 0.55
    keep = np.where(gaps, np.float32(0.05), keep).astype(np.float32)
    flat, flat_bg = img.reshape(-1, 3), bg.reshape(-1, 3)
    px = flat[idx].astype(np.float32)
    b = flat_bg[idx].astype(np.float32)
    wear = (alpha * (1.0 - keep))[:, None]
    flat[idx] = np.clip(px + wear * (b - px) + 0.5, 0, 255).astype(np.uint8)


def _local(img: np.ndarray, c: np.ndarray, half: int) -> Optional[Tuple[int, int, int, int]]:
    h, w = img.shape[:2]
    x0, y0 = int(c[0]) - half, int(c[1]) - half
    x1, y1 = x0 + 2 * half, y0 + 2 * half
    x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1c <= x0c or y1c <= y0c:
        return None
    return x0c, y0c, x1c, y1c


def _blob_mask(size: Tuple[int, int], centre: Tuple[float, float], radius_px: float, rng: np.random.Generator,
               lumps: int, aspect: float = 1.0) -> np.ndarray:
    """Irregular blob: union of jittered ellipses, ``(h, w) uint8`` 0-255 with anti-aliased edges."""
    m = np.zeros(size, np.uint8)
    ang = float(rng.uniform(0, 180))
    for _ in range(lumps):
        off = rng.normal(0, 0.45 * radius_px, size=2)
        r = radius_px * rng.uniform(0.4, 0.8)
        ax = (max(1.0, r * aspect), max(1.0, r))
        p = paint.to_cv_points(np.array([[centre[0] + off[0], centre[1] + off[1]]])).reshape(2)
        cv2.ellipse(m, (int(p[0]), int(p[1])), (int(ax[0] * 8), int(ax[1] * 8)), ang + float(rng.normal(0, 20)),
                    0, 360, 255, -1, cv2.LINE_AA, paint.SHIFT)
    return m


def _puddle(img: np.ndarray, c: np.ndarray, ppm: float, rng: np.random.Generator) -> None:
    """A shallow puddle: sky reflection (bright, smooth, bluish) inside a darker wet rim (in place)."""
    radius = rng.uniform(0.4, 1.1) * ppm
    half = int(radius * 2.5) + 4
    box = _local(img, c, half)
    if box is None:
        return
    x0, y0, x1, y1 = box
    sub = img[y0:y1, x0:x1].astype(np.float32)
    size = (y1 - y0, x1 - x0)
    centre = (c[0] - x0, c[1] - y0)
    water = _blob_mask(size, centre, radius, rng, lumps=5, aspect=rng.uniform(1.0, 2.0))
    wet = cv2.dilate(water, np.ones((3, 3), np.uint8), iterations=max(1, int(0.12 * ppm)))
    wet = cv2.GaussianBlur(wet, (0, 0), 0.05 * ppm + 0.5).astype(np.float32) / 255.0
    a = cv2.GaussianBlur(water, (0, 0), 0.02 * ppm + 0.5).astype(np.float32) / 255.0
    sub *= (1.0 - 0.45 * wet)[..., None]  # wet asphalt is darker
    sky = np.asarray(SKY_REFLECTION_BGR, np.float32)
    ripple = 1.0 + 0.08 * paint.value_noise(size, 0.3 * ppm, rng)
    refl = 0.3 * sub + 0.7 * sky[None, None, :] * ripple[..., None]
    sub += a[..., None] * (refl - sub)
    img[y0:y1, x0:x1] = np.clip(sub + 0.5, 0, 255).astype(np.uint8)


def _pothole(img: np.ndarray, c: np.ndarray, ppm: float, rng: np.random.Generator) -> None:
    """A pothole: dark, rough interior with a lighter broken rim (in place)."""
    radius = rng.uniform(0.15, 0.28) * ppm
    half = int(radius * 2.5) + 4
    box = _local(img, c, half)
    if box is None:
        return
    x0, y0, x1, y1 = box
    size = (y1 - y0, x1 - x0)
    centre = (c[0] - x0, c[1] - y0)
    hole = _blob_mask(size, centre, radius, rng, lumps=4, aspect=rng.uniform(1.0, 1.6))
    rim = cv2.dilate(hole, np.ones((3, 3), np.uint8), iterations=max(1, int(0.05 * ppm))).astype(np.float32) / 255.0
    a = hole.astype(np.float32) / 255.0
    sub = img[y0:y1, x0:x1].astype(np.float32)
    rough = 1.0 + 0.25 * rng.standard_normal(size).astype(np.float32)
    sub *= (1.0 + 0.15 * (rim - a))[..., None]  # broken edge catches light
    sub *= (1.0 - a * (1.0 - 0.35 * rough))[..., None]
    img[y0:y1, x0:x1] = np.clip(sub + 0.5, 0, 255).astype(np.uint8)


def _tree_shadow(img: np.ndarray, c: np.ndarray, ppm: float, rng: np.random.Generator) -> None:
    """A tree canopy's shadow: clustered leaf blobs with sun-flecks, soft edges, bluish skylight (in place)."""
    radius = rng.uniform(2.0, 3.8) * ppm
    half = int(radius * 1.6) + 4
    box = _local(img, c, half)
    if box is None:
        return
    x0, y0, x1, y1 = box
    size = (y1 - y0, x1 - x0)
    m = np.zeros(size, np.uint8)
    for _ in range(int(rng.integers(25, 45))):
        r = rng.uniform(0.1, 0.35) * radius
        off = rng.normal(0, 0.45 * radius, size=2)
        p = paint.to_cv_points(np.array([[c[0] - x0 + off[0], c[1] - y0 + off[1]]])).reshape(2)
        cv2.circle(m, (int(p[0]), int(p[1])), int(r * 8), 255, -1, cv2.LINE_AA, paint.SHIFT)
    flecks = paint.value_noise(size, 0.25 * ppm, rng) > 0.45
    m[flecks] = (m[flecks] * 0.25).astype(np.uint8)
    a = cv2.GaussianBlur(m, (0, 0), 0.08 * ppm + 0.5).astype(np.float32) / 255.0
    light = float(rng.uniform(0.4, 0.55))
    sub = img[y0:y1, x0:x1].astype(np.float32)
    for ch, tint in enumerate((1.12, 1.0, 0.92)):  # skylight in the shadow is bluer
        sub[..., ch] *= 1.0 - a * (1.0 - min(1.0, light * tint))
    img[y0:y1, x0:x1] = np.clip(sub + 0.5, 0, 255).astype(np.uint8)
