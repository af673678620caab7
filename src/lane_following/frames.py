"""Frame sources for offline tools: image files, folders, videos and ROS 1 bags.

The preprocess/detect CLI commands, benchmarks and regression tests read
recorded footage through :func:`iter_frames`, which hides where a frame came
from.  Bags are read with the pure-Python ``rosbags`` library (no ROS install
needed) and decoded with :mod:`lane_following.imgmsg`.

Every frame comes out as ``(H, W, 3) uint8`` BGR.  Anything that cannot be read
raises :class:`FrameSourceError` (a ``ValueError``) naming the path.  A video that
ends before the frame count its container declares (``CAP_PROP_FRAME_COUNT``) is
truncated: an error naming the frames read and expected, unless the caller allows
it (then a :class:`Truncation` is passed to ``on_truncated``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from lane_following.imgmsg import ImageFormatError, array_to_image, compressed_to_bgr, image_to_bgr

__all__ = [
    "BAG_EXTENSIONS",
    "Frame",
    "FrameSourceError",
    "IMAGE_EXTENSIONS",
    "Truncation",
    "VIDEO_EXTENSIONS",
    "input_kind",
    "iter_frames",
    "list_images",
    "read_image",
    "write_image_bag",
]

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm", ".pnm")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")
BAG_EXTENSIONS = (".bag",)
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")  # rosbags' normalised names
# A container whose frame count is estimated from duration x frame rate may be off by one: a shortfall of this
# many frames is not reported as truncation.
FRAME_COUNT_SLACK = 1


class FrameSourceError(ValueError):
    """An input that does not exist, has an unknown type, or cannot be decoded (the path is in the message)."""


@dataclass(frozen=True, eq=False)  # holds arrays: equality would be ambiguous
class Frame:
    """One input frame.

    Attributes:
        source: the file it came from (an image file, also for folders; the video or bag path).
        index: 0-based position within its input (the folder's sorted list, the video, the bag topic).
        image: ``(H, W, 3) uint8`` BGR.
        stamp: time (s): the bag's header stamp (the record time where the header stamp is zero),
            the video position; None for still images.
    """

    source: str
    index: int
    image: np.ndarray
    stamp: Optional[float] = None


@dataclass(frozen=True)
class Truncation:
    """A video that ended early.

    Attributes:
        source: the video file.
        frames_read: frames decoded.
        frames_expected: the container's frame count (``CAP_PROP_FRAME_COUNT``).
    """

    source: str
    frames_read: int
    frames_expected: int

    def message(self) -> str:
        return "%s: video truncated or damaged: read %d of %d frames (the container's frame count)" % (
            self.source, self.frames_read, self.frames_expected)


def list_images(folder: str) -> List[str]:
    """Image files directly inside ``folder`` (by extension, case-insensitive), sorted by name.

    Raises:
        FrameSourceError: ``folder`` is not a directory.
    """
    if not os.path.isdir(folder):
        raise FrameSourceError("%s: not a folder" % folder)
    names = sorted(n for n in os.listdir(folder)
                   if n.lower().endswith(IMAGE_EXTENSIONS) and os.path.isfile(os.path.join(folder, n)))
    return [os.path.join(folder, n) for n in names]


def input_kind(path: str) -> str:
    """``"folder"``, ``"image"``, ``"video"`` or ``"bag"``.

    Raises:
        FrameSourceError: the path does not exist or its extension is unknown.
    """
    if os.path.isdir(path):
        return "folder"
    if not os.path.exists(path):
        raise FrameSourceError("%s: no such file or folder" % path)
    ext = os.path.splitext(path)[1].lower()
    if ext in IMAGE_EXTENSIONS:
        return "image"
    if ext in VIDEO_EXTENSIONS:
        return "video"
    if ext in BAG_EXTENSIONS:
        return "bag"
    raise FrameSourceError("%s: unknown input type %r (images %s, videos %s, ROS 1 bags .bag, or a folder)"
                           % (path, ext, "/".join(IMAGE_EXTENSIONS), "/".join(VIDEO_EXTENSIONS)))


def iter_frames(inputs: Sequence[str], loop: bool = False, topic: Optional[str] = None,
                allow_truncated: bool = False,
                on_truncated: Optional[Callable[[Truncation], None]] = None) -> Iterator[Frame]:
    """Frames of every input, in order.

    Inputs are checked (existence, type) when this is called, so a typo fails at
    once; decoding errors surface when the bad frame is reached.

    Args:
        inputs: image files, folders of images (sorted by name, not recursive),
            video files (anything cv2.VideoCapture/FFmpeg reads) and ROS 1 bags.
        loop: start again from the first input after the last (forever).
        topic: the bag topic to read (sensor_msgs/Image or CompressedImage); None =
            the bag's only image topic.  Ignored for other inputs.
        allow_truncated: a video with fewer frames than its container declares is
            used as far as it goes (else :class:`FrameSourceError` once its last
            frame was yielded).
        on_truncated: with ``allow_truncated``, called with the :class:`Truncation`
            of each such video (the caller reports it).

    Returns:
        An iterator of :class:`Frame`.

    Raises:
        FrameSourceError: no inputs, a missing path, an unknown extension (here); an
            unreadable or corrupt file, an empty folder/video/topic, a missing or
            ambiguous topic, a truncated video without ``allow_truncated`` (while
            iterating).
    """
    if isinstance(inputs, str):
        inputs = [inputs]
    if not inputs:
        raise FrameSourceError("no inputs given")
    plan = [(str(p), input_kind(str(p))) for p in inputs]
    return _generate(plan, loop, topic, allow_truncated, on_truncated)


def _generate(plan: List[Tuple[str, str]], loop: bool, topic: Optional[str], allow_truncated: bool,
              on_truncated: Optional[Callable[[Truncation], None]]) -> Iterator[Frame]:
    while True:
        produced = 0
        for path, kind in plan:
            if kind == "folder":
                source = _folder_frames(path)
            elif kind == "image":
                source = iter([Frame(path, 0, read_image(path), None)])
            elif kind == "video":
                source = _video_frames(path, allow_truncated, on_truncated)
            else:
                source = _bag_frames(path, topic)
            for frame in source:
                produced += 1
                yield frame
        if not loop or produced == 0:
            return


def read_image(path: str) -> np.ndarray:
    """Read an image file as ``(H, W, 3) uint8`` BGR (grey and 16-bit files are converted).

    Raises:
        FrameSourceError: the file cannot be read or decoded.
    """
    try:
        data = np.fromfile(path, dtype=np.uint8)  # imdecode(fromfile) also copes with non-ASCII paths
    except OSError as exc:
        raise FrameSourceError("%s: cannot read: %s" % (path, exc)) from None
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None:
        raise FrameSourceError("%s: not a readable image (corrupt or unsupported)" % path)
    return image


def _folder_frames(folder: str) -> Iterator[Frame]:
    files = list_images(folder)
    if not files:
        raise FrameSourceError("%s: folder holds no images (%s)" % (folder, "/".join(IMAGE_EXTENSIONS)))
    for i, path in enumerate(files):
        yield Frame(path, i, read_image(path), None)


def _video_frames(path: str, allow_truncated: bool = False,
                  on_truncated: Optional[Callable[[Truncation], None]] = None) -> Iterator[Frame]:
    cap = cv2.VideoCapture(path)
    try:
        if not cap.isOpened():
            raise FrameSourceError("%s: cannot open video (corrupt or unsupported codec)" % path)
        index = 0
        while True:
            ok, image = cap.read()
            if not ok or image is None:
                break
            stamp = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if image.ndim == 2:
                image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
            yield Frame(path, index, image, stamp)
            index += 1
        expected = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)  # 0 or negative: the container does not say
        if index == 0:
            raise FrameSourceError("%s: video has no decodable frames%s"
                                   % (path, " (its container declares %d)" % expected if expected > 0 else ""))
        if expected - index > FRAME_COUNT_SLACK:
            cut = Truncation(path, index, expected)
            if not allow_truncated:
                raise FrameSourceError(cut.message() + "; allow it to use the frames read")
            if on_truncated is not None:
                on_truncated(cut)
    finally:
        cap.release()


def _bag_frames(path: str, topic: Optional[str]) -> Iterator[Frame]:
    # Imported here: rosbags is only needed for bags and takes a while to import.
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    try:
        reader = AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS1_NOETIC))
        reader.open()
    except Exception as exc:  # rosbags raises its own (non-ValueError) types for every kind of damage
        raise FrameSourceError("%s: not a readable ROS 1 bag: %s" % (path, exc)) from None
    try:
        connections = _image_connections(path, reader, topic)
        index = 0
        try:
            for conn, record_ns, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, conn.msgtype)
                image = _decode(path, conn, index, msg)
                yield Frame(path, index, image, _stamp(msg, record_ns))
                index += 1
        except FrameSourceError:
            raise
        except Exception as exc:
            raise FrameSourceError("%s: corrupt bag at message %d on %s: %s"
                                   % (path, index, connections[0].topic, exc)) from None
        if index == 0:
            raise FrameSourceError("%s: topic %s has no messages" % (path, connections[0].topic))
    finally:
        reader.close()


def _image_connections(path: str, reader: Any, topic: Optional[str]) -> List[Any]:
    image_topics = sorted({c.topic for c in reader.connections if c.msgtype in IMAGE_TYPES})
    if topic is None:
        if not image_topics:
            raise FrameSourceError("%s: bag has no sensor_msgs/Image or CompressedImage topic" % path)
        if len(image_topics) > 1:
            raise FrameSourceError("%s: bag has several image topics %s; choose one with topic="
                                   % (path, image_topics))
        topic = image_topics[0]
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        raise FrameSourceError("%s: bag has no topic %s (image topics: %s)" % (path, topic, image_topics or "none"))
    if any(c.msgtype not in IMAGE_TYPES for c in connections):
        raise FrameSourceError("%s: topic %s is %s, not sensor_msgs/Image or CompressedImage"
                               % (path, topic, connections[0].msgtype))
    return connections


def _decode(path: str, conn: Any, index: int, msg: Any) -> np.ndarray:
    try:
        if conn.msgtype.endswith("CompressedImage"):
            return compressed_to_bgr(msg)
        return image_to_bgr(msg)
    except ImageFormatError as exc:
        raise FrameSourceError("%s: message %d on %s: %s" % (path, index, conn.topic, exc)) from None


def _stamp(msg: Any, record_ns: int) -> float:
    stamp = msg.header.stamp
    if stamp.sec == 0 and stamp.nanosec == 0:
        return record_ns * 1e-9  # an unset header stamp: the record time is the best there is
    return stamp.sec + stamp.nanosec * 1e-9


def write_image_bag(path: str, frames: Iterable[Tuple[float, np.ndarray]], topic: str = "/camera/image_raw",
                    encoding: str = "bgr8", compressed: Optional[str] = None, frame_id: str = "camera",
                    compression: str = "bz2") -> int:
    """Write frames to a new ROS 1 bag with rosbags' writer (test data, recordings of synthetic drives).

    Args:
        path: the bag to create (must not exist).
        frames: ``(stamp_s, image)`` pairs; ``image`` as :func:`lane_following.imgmsg.array_to_image`
            takes it for ``encoding`` (or BGR/mono for ``compressed``).
        topic: the topic name.
        encoding: the sensor_msgs/Image encoding (ignored when ``compressed``).
        compressed: None for sensor_msgs/Image; ``"png"`` or ``"jpeg"`` for sensor_msgs/CompressedImage.
        frame_id: header.frame_id.
        compression: chunk compression, ``"bz2"``, ``"lz4"`` or ``"none"``.

    Returns:
        The number of messages written.  Header stamps and record times both equal ``stamp_s``.

    Raises:
        FrameSourceError: the bag exists, or an unknown compression or image format.
        lane_following.imgmsg.ImageFormatError: an image that does not fit ``encoding``.
    """
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    if os.path.exists(path):
        raise FrameSourceError("%s: exists already, not overwriting" % path)
    if compression not in ("bz2", "lz4", "none"):
        raise FrameSourceError("%s: unknown bag compression %r (bz2, lz4, none)" % (path, compression))
    if compressed not in (None, "png", "jpeg"):
        raise FrameSourceError("%s: unknown compressed format %r (png, jpeg)" % (path, compressed))
    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    msgtype = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    writer = Writer(Path(path))
    if compression != "none":
        writer.set_compression(getattr(Writer.CompressionFormat, compression.upper()))
    count = 0
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for seq, (stamp_s, image) in enumerate(frames):
            ns = int(round(stamp_s * 1e9))
            header = types["std_msgs/msg/Header"](
                seq=seq, stamp=types["builtin_interfaces/msg/Time"](sec=ns // 10 ** 9, nanosec=ns % 10 ** 9),
                frame_id=frame_id)
            if compressed:
                ok, buf = cv2.imencode("." + ("jpg" if compressed == "jpeg" else "png"), image)
                if not ok:
                    raise ImageFormatError("cannot encode a %s image as %s" % (image.shape, compressed))
                msg = types[msgtype](header=header, format=compressed, data=buf.reshape(-1))
            else:
                fields = array_to_image(image, encoding, _Fields())
                msg = types[msgtype](header=header, height=fields.height, width=fields.width,
                                     encoding=fields.encoding, is_bigendian=fields.is_bigendian,
                                     step=fields.step, data=np.frombuffer(fields.data, dtype=np.uint8))
            writer.write(conn, ns, store.serialize_ros1(msg, msgtype))
            count += 1
    return count


class _Fields:
    """A plain attribute holder filled by array_to_image."""
