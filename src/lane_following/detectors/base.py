"""The detector interface: one typed result, one abstract base, one registry.

Every lane detector (paper section VI) takes the preprocessed frame and returns
a :class:`LaneEstimate` in that frame's pixel coordinates.  The controller
(paper section VII) only needs ``cx``, ``cy``, ``midx`` and the height.
"""
from __future__ import annotations

import abc
import time
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple, Type

import numpy as np

from lane_following.params import ConfigBase

from lane_following.lane import LaneEstimate, LaneStatus, Segment  # noqa: F401  (re-exported)


@dataclass(frozen=True)
class DetectorOutput:
    """An estimate plus, on request, a BGR debug image ``(H, W, 3) uint8``."""

    estimate: LaneEstimate
    debug: Optional[np.ndarray] = field(default=None, compare=False)


class LaneDetector(abc.ABC):
    """Base of all detectors.

    Subclasses set ``name``, ``Config`` (a :class:`ConfigBase` subclass whose
    ``CFG`` names the algorithm's ``.cfg``) and ``INPUT`` (which image they
    take: ``"preprocessed"`` = the preprocessor's mono8 output, or ``"gray"``
    = the cropped grayscale frame, for detectors that must see texture), and
    implement :meth:`_detect`.  State kept between frames is documented in the
    subclass and cleared by :meth:`reset`.
    """

    name: str = ""
    Config: Type[ConfigBase] = ConfigBase
    INPUT: str = "preprocessed"

    def __init__(self, config: Optional[ConfigBase] = None) -> None:
        self.config = config if config is not None else self.Config()
        self.reset()

    def configure(self, config: ConfigBase) -> None:
        """Swap in a new (already validated) config; state is kept."""
        if not isinstance(config, self.Config):
            raise TypeError("%s expects %s, got %s" % (self.name, self.Config.__name__, type(config).__name__))
        self.config = config

    def reset(self) -> None:  # noqa: B027 - optional hook, most detectors are stateless
        """Forget state kept between frames. Override when there is any."""

    def detect(self, image: np.ndarray, debug: bool = False) -> DetectorOutput:
        """Run on one frame.

        Args:
            image: ``(H, W) uint8`` (or ``(H, W, 3) uint8`` BGR, converted to gray).
            debug: also return a debug image.

        Returns:
            the estimate with ``processing_ms`` filled in, and the debug image if asked.
        """
        image = as_gray(image)
        t0 = time.perf_counter()
        estimate, debug_img = self._detect(image, debug)
        ms = (time.perf_counter() - t0) * 1000.0
        estimate = _with_ms(estimate, ms)
        return DetectorOutput(estimate, debug_img)

    @abc.abstractmethod
    def _detect(self, image: np.ndarray, debug: bool) -> Tuple[LaneEstimate, Optional[np.ndarray]]:
        """Detect on ``(H, W) uint8``; never modify ``image``."""


def _with_ms(estimate: LaneEstimate, ms: float) -> LaneEstimate:
    from dataclasses import replace

    return replace(estimate, processing_ms=ms)


def as_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W) uint8`` view/copy of a mono or BGR frame; raises ``ValueError`` on anything else."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError("detector input must be uint8, got %s" % image.dtype)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 3:
        import cv2

        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim != 2 or image.shape[0] < 2 or image.shape[1] < 2:
        raise ValueError("detector input must be (H, W) or (H, W, 3), got shape %s" % (image.shape,))
    return image


# Every algorithm's module has the algorithm's name (lane_following/detectors/<name>.py).
ALGORITHMS = ("largest_contour", "lsrl", "kmeans", "dbscan", "deeplsd", "birdseye_track")


class _Registry(dict):
    """name -> detector class; reading it imports every algorithm module first (so listing it is complete).

    :func:`detector_class` imports one algorithm only: a node running K-Means never loads torch.
    """

    def _load(self) -> None:
        for name in ALGORITHMS:
            _import_algorithm(name)

    def __getitem__(self, key: str) -> Type[LaneDetector]:
        self._load()
        return dict.__getitem__(self, key)

    def __contains__(self, key: object) -> bool:
        self._load()
        return dict.__contains__(self, key)

    def __iter__(self):  # type: ignore[no-untyped-def]
        self._load()
        return dict.__iter__(self)

    def __len__(self) -> int:
        self._load()
        return dict.__len__(self)

    def keys(self):  # type: ignore[no-untyped-def]
        self._load()
        return dict.keys(self)

    def items(self):  # type: ignore[no-untyped-def]
        self._load()
        return dict.items(self)

    def values(self):  # type: ignore[no-untyped-def]
        self._load()
        return dict.values(self)

    def get(self, key: str, default: Any = None) -> Any:
        self._load()
        return dict.get(self, key, default)


DETECTORS: Dict[str, Type[LaneDetector]] = _Registry()


def _import_algorithm(name: str) -> None:
    import importlib

    importlib.import_module("lane_following.detectors." + name)


def register(cls: Type[LaneDetector]) -> Type[LaneDetector]:
    """Class decorator adding a detector to :data:`DETECTORS` under ``cls.name``."""
    if not cls.name:
        raise ValueError("detector class %s has no name" % cls.__name__)
    dict.__setitem__(DETECTORS, cls.name, cls)
    return cls


def detector_class(name: str) -> Type[LaneDetector]:
    """The class registered as ``name``, importing only that algorithm's module.

    Raises:
        KeyError: no such algorithm.
    """
    if name in ALGORITHMS:
        _import_algorithm(name)
    cls = dict.get(DETECTORS, name)
    if cls is None:
        raise KeyError("unknown detector %r; known: %s" % (name, ", ".join(sorted(DETECTORS))))
    return cls


def create(name: str, config: Any = None) -> LaneDetector:
    """Instantiate a registered detector by name; ``config`` may be a mapping (strict: an unknown key is a
    :class:`~lane_following.params.ConfigError`) or a config object."""
    cls = detector_class(name)
    if config is not None and not isinstance(config, ConfigBase):
        config = cls.Config.from_mapping(config, strict=True)
    return cls(config)
