"""``sensor_msgs/Image`` and ``CompressedImage`` <-> numpy, without cv_bridge.

Debian's cv_bridge is built against numpy 1 and breaks under numpy 2, and the
node code only needs a handful of encodings, so the conversion is done here.
Everything is duck-typed: any object with the fields of ``sensor_msgs/Image``
(``height``, ``width``, ``encoding``, ``is_bigendian``, ``step``, ``data``) or
``sensor_msgs/CompressedImage`` (``format``, ``data``) works, so this module
never imports a message package (paper section IV: the Preprocessor node
receives ``image_raw`` and publishes ``lane/preprocessed``).

``data`` may be ``bytes``/``bytearray``/``memoryview`` (rospy), a 1-D ``uint8``
numpy array (``rosbags``) or a sequence of ints.

Every malformed message raises :class:`ImageFormatError` (a ``ValueError``).
"""
from __future__ import annotations

from typing import Any, Dict, Tuple

import cv2
import numpy as np

__all__ = [
    "ENCODINGS",
    "ImageFormatError",
    "array_to_image",
    "compressed_to_array",
    "compressed_to_bgr",
    "image_to_array",
    "image_to_bgr",
    "image_to_mono8",
]

#: encoding -> (channels, numpy dtype of one channel)
ENCODINGS: Dict[str, Tuple[int, Any]] = {
    "bgr8": (3, np.uint8),
    "rgb8": (3, np.uint8),
    "bgra8": (4, np.uint8),
    "rgba8": (4, np.uint8),
    "mono8": (1, np.uint8),
    "8UC1": (1, np.uint8),
    "8UC3": (3, np.uint8),
    "mono16": (1, np.uint16),
    "16UC1": (1, np.uint16),
}

# cv2 colour conversions to BGR and to grey for the 3/4-channel encodings; 8UC3 follows OpenCV (BGR order).
_TO_BGR = {"rgb8": cv2.COLOR_RGB2BGR, "bgra8": cv2.COLOR_BGRA2BGR, "rgba8": cv2.COLOR_RGBA2BGR}
_TO_GRAY = {"bgr8": cv2.COLOR_BGR2GRAY, "8UC3": cv2.COLOR_BGR2GRAY, "rgb8": cv2.COLOR_RGB2GRAY,
            "bgra8": cv2.COLOR_BGRA2GRAY, "rgba8": cv2.COLOR_RGBA2GRAY}


class ImageFormatError(ValueError):
    """A message that cannot be an image: bad size, step, encoding or compressed payload."""


def _field(msg: Any, name: str) -> Any:
    try:
        return getattr(msg, name)
    except AttributeError:
        raise ImageFormatError("image message has no field %r (got %s)" % (name, type(msg).__name__)) from None


def _as_int(msg: Any, name: str) -> int:
    value = _field(msg, name)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ImageFormatError("image field %s must be an integer, got %r" % (name, value))
    return int(value)


def _as_buffer(data: Any) -> np.ndarray:
    """``data`` as a 1-D uint8 array (a view where possible; the caller copies)."""
    if isinstance(data, np.ndarray):
        if data.dtype != np.uint8 or data.ndim != 1:
            raise ImageFormatError("image data array must be 1-D uint8, got %s %s" % (data.dtype, data.shape))
        return data
    if isinstance(data, (bytes, bytearray, memoryview)):
        return np.frombuffer(data, dtype=np.uint8)
    if isinstance(data, str):
        # Python 2 rospy carried uint8[] as str; a str here is a bug upstream, not image bytes.
        raise ImageFormatError("image data must be bytes, got str")
    try:
        arr = np.asarray(data)
    except (TypeError, ValueError) as exc:
        raise ImageFormatError("image data is not a byte sequence: %s" % exc) from None
    if arr.ndim != 1 or arr.dtype.kind not in "iu" or (arr.size and (arr.min() < 0 or arr.max() > 255)):
        raise ImageFormatError("image data must be a sequence of bytes 0-255, got %s %s" % (arr.dtype, arr.shape))
    return arr.astype(np.uint8)


def image_to_array(msg: Any, copy: bool = True) -> np.ndarray:
    """Decode a ``sensor_msgs/Image`` into its native layout.

    Args:
        msg: an object with ``height``, ``width``, ``encoding``, ``is_bigendian``,
            ``step`` (bytes per row, >= width * channels * bytes per channel; rows may be
            padded) and ``data`` (exactly ``step * height`` bytes).
        copy: True: a new C-contiguous array that never aliases ``msg.data``. False: for
            8-bit encodings, a view on ``msg.data`` without any copy (read-only when the data
            is ``bytes``, as rospy delivers it; rows strided when padded); the nodes use this,
            since the frame is only read and a 640x480 bgr8 copy is 0.9 MB a frame. 16-bit
            encodings are always converted (byte order).

    Returns:
        ``(H, W, 3) uint8`` for bgr8/rgb8/8UC3 (channel order as encoded),
        ``(H, W, 4) uint8`` for bgra8/rgba8, ``(H, W) uint8`` for mono8/8UC1,
        ``(H, W) uint16`` (native byte order) for mono16/16UC1.

    Raises:
        ImageFormatError: unknown encoding, zero or negative size, a step too small
            for the width, or ``len(data) != step * height``.
    """
    height = _as_int(msg, "height")
    width = _as_int(msg, "width")
    step = _as_int(msg, "step")
    encoding = _field(msg, "encoding")
    big_endian = bool(_field(msg, "is_bigendian"))
    if encoding not in ENCODINGS:
        raise ImageFormatError("unsupported image encoding %r (supported: %s)" % (encoding, ", ".join(ENCODINGS)))
    channels, dtype = ENCODINGS[encoding]
    if height <= 0 or width <= 0:
        raise ImageFormatError("image size must be positive, got %dx%d (width x height)" % (width, height))
    itemsize = np.dtype(dtype).itemsize
    row_bytes = width * channels * itemsize
    if step < row_bytes:
        raise ImageFormatError("step %d < width %d * %d channels * %d bytes = %d for %s"
                               % (step, width, channels, itemsize, row_bytes, encoding))
    buf = _as_buffer(_field(msg, "data"))
    if buf.size != step * height:
        raise ImageFormatError("len(data) = %d but step * height = %d * %d = %d"
                               % (buf.size, step, height, step * height))
    rows = buf.reshape(height, step)[:, :row_bytes]
    if copy or itemsize != 1:
        # Slicing off the row padding and copying in one go gives a contiguous array that never aliases msg.data.
        rows = np.array(rows, dtype=np.uint8, order="C", copy=True)
    if itemsize == 2:
        wire = np.dtype(">u2") if big_endian else np.dtype("<u2")
        # astype to the native uint16 swaps the bytes exactly when the wire order differs from the host's.
        return rows.view(wire).reshape(height, width).astype(np.uint16)
    if channels == 1:
        return rows.reshape(height, width)
    return rows.reshape(height, width, channels)


def image_to_bgr(msg: Any, copy: bool = True) -> np.ndarray:
    """Decode a ``sensor_msgs/Image`` into ``(H, W, 3) uint8`` BGR.

    Colour encodings are reordered (alpha dropped); mono8 is replicated into three
    channels; mono16/16UC1 is scaled to 8 bits by ``>> 8`` first. With ``copy`` False a
    bgr8/8UC3 image is a read-only view on ``msg.data`` (see :func:`image_to_array`).

    Raises:
        ImageFormatError: see :func:`image_to_array`.
    """
    arr = image_to_array(msg, copy=copy)
    encoding = msg.encoding
    if encoding in ("bgr8", "8UC3"):
        return arr
    if encoding in _TO_BGR:
        return cv2.cvtColor(arr, _TO_BGR[encoding])
    return cv2.cvtColor(_mono_to_8(arr), cv2.COLOR_GRAY2BGR)


def image_to_mono8(msg: Any, copy: bool = True) -> np.ndarray:
    """Decode a ``sensor_msgs/Image`` into ``(H, W) uint8`` grey.

    Colour encodings use OpenCV's luma weights (0.299 R + 0.587 G + 0.114 B);
    mono16/16UC1 keeps the high byte (``>> 8``). With ``copy`` False a mono8/8UC1 image is
    a read-only view on ``msg.data`` (see :func:`image_to_array`).

    Raises:
        ImageFormatError: see :func:`image_to_array`.
    """
    arr = image_to_array(msg, copy=copy)
    encoding = msg.encoding
    if encoding in _TO_GRAY:
        return cv2.cvtColor(arr, _TO_GRAY[encoding])
    return _mono_to_8(arr)


def _mono_to_8(arr: np.ndarray) -> np.ndarray:
    if arr.dtype == np.uint16:
        return (arr >> 8).astype(np.uint8)
    return arr


def array_to_image(array: np.ndarray, encoding: str, msg: Any) -> Any:
    """Fill ``msg`` (e.g. a fresh ``sensor_msgs.msg.Image``) from an array.

    Sets ``height``, ``width``, ``encoding``, ``is_bigendian = 0``,
    ``step = width * channels * bytes`` and ``data`` (``bytes``, little-endian for
    16-bit).  The header is left to the caller.

    Args:
        array: ``(H, W) uint8`` for mono8/8UC1, ``(H, W) uint16`` for mono16/16UC1,
            ``(H, W, 3) uint8`` for bgr8/rgb8/8UC3, ``(H, W, 4) uint8`` for bgra8/rgba8.
            ``(H, W, 1)`` is accepted for single-channel encodings.
        encoding: one of :data:`ENCODINGS`.
        msg: the message object to fill.

    Returns:
        ``msg``.

    Raises:
        ImageFormatError: unknown encoding, or shape/dtype not matching the encoding.
    """
    if encoding not in ENCODINGS:
        raise ImageFormatError("unsupported image encoding %r (supported: %s)" % (encoding, ", ".join(ENCODINGS)))
    if not isinstance(array, np.ndarray):
        raise ImageFormatError("array_to_image needs a numpy array, got %s" % type(array).__name__)
    channels, dtype = ENCODINGS[encoding]
    shape = array.shape
    if channels == 1 and array.ndim == 3 and shape[2] == 1:
        array = array[:, :, 0]
        shape = array.shape
    ok_shape = (array.ndim == 2) if channels == 1 else (array.ndim == 3 and shape[2] == channels)
    if not ok_shape:
        want = "(H, W)" if channels == 1 else "(H, W, %d)" % channels
        raise ImageFormatError("%s needs a %s array, got shape %s" % (encoding, want, shape))
    if array.dtype != dtype:
        raise ImageFormatError("%s needs dtype %s, got %s" % (encoding, np.dtype(dtype).name, array.dtype))
    height, width = int(shape[0]), int(shape[1])
    if height == 0 or width == 0:
        raise ImageFormatError("cannot publish an empty %dx%d image" % (width, height))
    if array.dtype.itemsize == 2:
        array = array.astype("<u2", copy=False)  # is_bigendian = 0 means little-endian on the wire
    msg.height = height
    msg.width = width
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = width * channels * array.dtype.itemsize
    msg.data = np.ascontiguousarray(array).tobytes()
    return msg


def compressed_to_array(msg: Any) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG or PNG) with ``cv2.imdecode``.

    ``format`` may be ``"jpeg"``, ``"png"`` or image_transport's
    ``"bgr8; jpeg compressed bgr8"`` form; an empty format lets the payload's
    magic bytes decide.  image_transport always compresses colour as BGR, so the
    result is BGR whatever the original encoding was.

    Returns:
        ``(H, W, 3) uint8`` BGR for colour payloads (alpha dropped), ``(H, W) uint8``
        for 8-bit grey, ``(H, W) uint16`` for 16-bit grey PNG.

    Raises:
        ImageFormatError: a format other than JPEG/PNG, or data that does not decode.
    """
    fmt = str(_field(msg, "format")).lower()
    if fmt.strip() and not any(k in fmt for k in ("jpeg", "jpg", "png")):
        raise ImageFormatError("unsupported compressed image format %r (jpeg or png only)" % fmt)
    if "compresseddepth" in fmt:
        raise ImageFormatError("compressedDepth images are not supported (format %r)" % fmt)
    buf = _as_buffer(_field(msg, "data"))
    if buf.size == 0:
        raise ImageFormatError("compressed image has no data")
    try:
        arr = cv2.imdecode(np.ascontiguousarray(buf), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise ImageFormatError("compressed image does not decode (%s): %s" % (fmt or "no format", exc)) from None
    if arr is None or arr.size == 0:
        raise ImageFormatError("compressed image does not decode (format %r, %d bytes)" % (fmt, buf.size))
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim == 3 and arr.shape[2] == 4:
        arr = cv2.cvtColor(arr, cv2.COLOR_BGRA2BGR)
    if arr.dtype not in (np.uint8, np.uint16) or (arr.ndim == 3 and arr.dtype != np.uint8):
        raise ImageFormatError("compressed image decodes to unsupported %s %s" % (arr.dtype, arr.shape))
    return np.ascontiguousarray(arr)


def compressed_to_bgr(msg: Any) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` into ``(H, W, 3) uint8`` BGR.

    Grey payloads are replicated into three channels (16-bit scaled by ``>> 8``).

    Raises:
        ImageFormatError: see :func:`compressed_to_array`.
    """
    arr = compressed_to_array(msg)
    if arr.ndim == 2:
        return cv2.cvtColor(_mono_to_8(arr), cv2.COLOR_GRAY2BGR)
    return arr
