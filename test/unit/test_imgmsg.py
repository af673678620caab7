"""lane_following.imgmsg: sensor_msgs/Image <-> numpy without cv_bridge or any ROS import."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from lane_following.imgmsg import (
    ENCODINGS,
    ImageFormatError,
    array_to_image,
    compressed_to_array,
    compressed_to_bgr,
    image_to_array,
    image_to_bgr,
    image_to_mono8,
)


class FakeImage:
    """The fields of sensor_msgs/Image (no ROS import)."""

    def __init__(self, height=0, width=0, encoding="", is_bigendian=0, step=0, data=b""):
        self.height, self.width, self.encoding = height, width, encoding
        self.is_bigendian, self.step, self.data = is_bigendian, step, data


class FakeCompressed:
    def __init__(self, fmt, data):
        self.format, self.data = fmt, data


def _sample(encoding, h=5, w=7, seed=0):
    channels, dtype = ENCODINGS[encoding]
    rng = np.random.default_rng(seed)
    hi = 65535 if dtype == np.uint16 else 255
    shape = (h, w) if channels == 1 else (h, w, channels)
    return rng.integers(0, hi + 1, size=shape).astype(dtype)


def _padded_msg(arr, encoding, pad, big_endian=False):
    """A message built by hand: rows padded with ``pad`` junk bytes, optional big-endian 16-bit."""
    h, w = arr.shape[:2]
    wire = arr.astype(">u2") if (arr.dtype == np.uint16 and big_endian) else arr.astype(arr.dtype.newbyteorder("<"))
    rows = wire.reshape(h, -1).view(np.uint8).reshape(h, -1)
    junk = np.full((h, pad), 0xAB, dtype=np.uint8)
    data = np.hstack([rows, junk]).tobytes()
    return FakeImage(h, w, encoding, int(big_endian), rows.shape[1] + pad, data)


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
def test_round_trip_every_encoding(encoding):
    arr = _sample(encoding)
    msg = array_to_image(arr, encoding, FakeImage())
    channels, dtype = ENCODINGS[encoding]
    assert msg.is_bigendian == 0
    assert msg.step == arr.shape[1] * channels * np.dtype(dtype).itemsize
    assert isinstance(msg.data, bytes) and len(msg.data) == msg.step * msg.height
    back = image_to_array(msg)
    assert back.dtype == dtype and back.shape == arr.shape
    np.testing.assert_array_equal(back, arr)


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize("pad", [1, 3, 8])
def test_padded_rows_every_encoding(encoding, pad):
    arr = _sample(encoding, seed=pad)
    msg = _padded_msg(arr, encoding, pad)
    np.testing.assert_array_equal(image_to_array(msg), arr)


@pytest.mark.parametrize("encoding", ["mono16", "16UC1"])
def test_big_endian_16_bit(encoding):
    arr = np.array([[0x0102, 0xFF00, 0x00FF], [0x1234, 0x0000, 0xFFFF]], dtype=np.uint16)
    msg = _padded_msg(arr, encoding, pad=2, big_endian=True)
    assert msg.data[:2] == b"\x01\x02"  # really big-endian on the wire
    out = image_to_array(msg)
    np.testing.assert_array_equal(out, arr)
    assert out.dtype == np.uint16 and out.dtype.isnative
    np.testing.assert_array_equal(image_to_mono8(msg), (arr >> 8).astype(np.uint8))


def test_little_endian_16_bit_bytes():
    arr = np.array([[0x0102]], dtype=np.uint16)
    msg = array_to_image(arr, "mono16", FakeImage())
    assert msg.data == b"\x02\x01"
    assert image_to_array(msg)[0, 0] == 0x0102


def test_result_does_not_alias_message_data():
    arr = _sample("bgr8")
    buf = bytearray(array_to_image(arr, "bgr8", FakeImage()).data)
    msg = FakeImage(arr.shape[0], arr.shape[1], "bgr8", 0, arr.shape[1] * 3, buf)
    out = image_to_array(msg)
    assert out.flags.c_contiguous and out.flags.writeable
    out[:] = 0
    assert bytes(buf) == arr.tobytes()  # writing the result left the message alone
    buf[0] ^= 0xFF
    assert out[0, 0, 0] == 0  # and changing the message does not change the result


def test_numpy_and_list_data_accepted():
    arr = _sample("mono8")
    flat = arr.reshape(-1)
    msg = FakeImage(arr.shape[0], arr.shape[1], "mono8", 0, arr.shape[1], flat.copy())
    np.testing.assert_array_equal(image_to_array(msg), arr)
    msg.data = flat.tolist()
    np.testing.assert_array_equal(image_to_array(msg), arr)


def test_image_to_bgr_conversions():
    bgr = _sample("bgr8")
    rgb = bgr[:, :, ::-1].copy()
    np.testing.assert_array_equal(image_to_bgr(array_to_image(rgb, "rgb8", FakeImage())), bgr)
    bgra = np.dstack([bgr, np.full(bgr.shape[:2], 7, np.uint8)])
    np.testing.assert_array_equal(image_to_bgr(array_to_image(bgra, "bgra8", FakeImage())), bgr)
    rgba = np.dstack([rgb, np.full(bgr.shape[:2], 7, np.uint8)])
    np.testing.assert_array_equal(image_to_bgr(array_to_image(rgba, "rgba8", FakeImage())), bgr)
    np.testing.assert_array_equal(image_to_bgr(array_to_image(bgr, "8UC3", FakeImage())), bgr)
    mono = _sample("mono8")
    out = image_to_bgr(array_to_image(mono, "mono8", FakeImage()))
    assert out.shape == mono.shape + (3,)
    for c in range(3):
        np.testing.assert_array_equal(out[:, :, c], mono)
    m16 = _sample("mono16")
    np.testing.assert_array_equal(image_to_bgr(array_to_image(m16, "16UC1", FakeImage()))[:, :, 1],
                                  (m16 >> 8).astype(np.uint8))


def test_image_to_mono8_conversions():
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[0, 0] = (255, 0, 0)  # blue
    bgr[0, 1] = (0, 0, 255)  # red
    bgr[1, :] = (200, 200, 200)
    expected = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    assert expected[0, 0] != expected[0, 1]  # the channel order matters for this check
    for enc, arr in (("bgr8", bgr), ("rgb8", bgr[:, :, ::-1].copy()),
                     ("bgra8", np.dstack([bgr, np.zeros((2, 2), np.uint8)])),
                     ("rgba8", np.dstack([bgr[:, :, ::-1], np.zeros((2, 2), np.uint8)]))):
        np.testing.assert_array_equal(image_to_mono8(array_to_image(arr, enc, FakeImage())), expected)
    mono = _sample("8UC1")
    np.testing.assert_array_equal(image_to_mono8(array_to_image(mono, "8UC1", FakeImage())), mono)


# ---- malformed messages: every one raises ImageFormatError ----------------

def _good():
    return FakeImage(2, 3, "bgr8", 0, 9, bytes(18))


@pytest.mark.parametrize("change", [
    dict(data=bytes(17)),  # len(data) != step * height
    dict(data=bytes(19)),
    dict(step=8, data=bytes(16)),  # step < width * channels
    dict(encoding="yuv422"),  # unknown encoding
    dict(encoding="BGR8"),
    dict(width=0, step=0, data=b""),  # zero size
    dict(height=0, data=b""),
    dict(height=-1),
    dict(width=2.0),  # not an int
    dict(data="not bytes"),
    dict(data=np.zeros(18, dtype=np.float32)),
    dict(data=[0] * 17 + [300]),
])
def test_malformed_image_raises(change):
    msg = _good()
    image_to_array(msg)  # the unchanged message is fine
    for k, v in change.items():
        setattr(msg, k, v)
    with pytest.raises(ImageFormatError):
        image_to_array(msg)
    with pytest.raises(ImageFormatError):
        image_to_bgr(msg)


def test_missing_field_raises():
    class NoStep:
        height, width, encoding, is_bigendian, data = 1, 1, "mono8", 0, b"\x00"

    with pytest.raises(ImageFormatError, match="step"):
        image_to_array(NoStep())


def test_16_bit_step_too_small():
    msg = FakeImage(1, 3, "mono16", 0, 5, bytes(5))
    with pytest.raises(ImageFormatError, match="step"):
        image_to_array(msg)


@pytest.mark.parametrize("arr,encoding", [
    (np.zeros((2, 3), np.uint8), "bgr8"),  # mono into colour
    (np.zeros((2, 3, 3), np.uint8), "mono8"),
    (np.zeros((2, 3, 3), np.uint8), "bgra8"),
    (np.zeros((2, 3), np.uint16), "mono8"),  # wrong dtype
    (np.zeros((2, 3), np.uint8), "mono16"),
    (np.zeros((2, 3, 3), np.float32), "bgr8"),
    (np.zeros((0, 3), np.uint8), "mono8"),  # empty
    (np.zeros((2, 3), np.uint8), "nv12"),  # unknown encoding
])
def test_array_to_image_validates(arr, encoding):
    with pytest.raises(ImageFormatError):
        array_to_image(arr, encoding, FakeImage())


def test_array_to_image_rejects_non_arrays():
    with pytest.raises(ImageFormatError):
        array_to_image([[1, 2], [3, 4]], "mono8", FakeImage())


def test_array_to_image_accepts_single_channel_3d_and_views():
    arr = _sample("mono8", h=6, w=8)
    msg = array_to_image(arr[:, :, None], "mono8", FakeImage())
    np.testing.assert_array_equal(image_to_array(msg), arr)
    view = arr[::2, 1::2]  # non-contiguous
    np.testing.assert_array_equal(image_to_array(array_to_image(view, "mono8", FakeImage())), view)


# ---- compressed ------------------------------------------------------------

def test_compressed_png_round_trip_exact():
    bgr = _sample("bgr8", h=16, w=20)
    ok, buf = cv2.imencode(".png", bgr)
    assert ok
    np.testing.assert_array_equal(compressed_to_array(FakeCompressed("png", buf.tobytes())), bgr)
    np.testing.assert_array_equal(
        compressed_to_array(FakeCompressed("bgr8; png compressed bgr8", buf.reshape(-1))), bgr)
    mono = _sample("mono8", h=16, w=20)
    ok, buf = cv2.imencode(".png", mono)
    out = compressed_to_array(FakeCompressed("mono8; png compressed ", buf.tobytes()))
    assert out.shape == mono.shape
    np.testing.assert_array_equal(out, mono)
    assert compressed_to_bgr(FakeCompressed("png", buf.tobytes())).shape == mono.shape + (3,)


def test_compressed_jpeg_close():
    bgr = np.zeros((32, 32, 3), np.uint8)
    bgr[:, 16:] = (40, 120, 200)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])
    out = compressed_to_array(FakeCompressed("jpeg", buf.tobytes()))
    assert out.shape == bgr.shape and out.dtype == np.uint8
    assert np.abs(out.astype(int) - bgr).mean() < 3.0


@pytest.mark.parametrize("msg", [
    FakeCompressed("jpeg", b""),
    FakeCompressed("jpeg", b"\xff\xd8 definitely not a jpeg"),
    FakeCompressed("png", bytes(100)),
    FakeCompressed("theora", cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes()),
    FakeCompressed("16UC1; compressedDepth png", cv2.imencode(".png", np.zeros((4, 4), np.uint8))[1].tobytes()),
])
def test_compressed_malformed_raises(msg):
    with pytest.raises(ImageFormatError):
        compressed_to_array(msg)


def test_image_format_error_is_value_error():
    assert issubclass(ImageFormatError, ValueError)


@pytest.mark.parametrize("encoding", sorted(ENCODINGS))
@pytest.mark.parametrize("pad", (0, 3))
def test_view_decode_equals_the_copy_and_shares_the_buffer_for_8_bit(encoding, pad):
    arr = _sample(encoding, seed=3)
    msg = _padded_msg(arr, encoding, pad)
    view = image_to_array(msg, copy=False)
    np.testing.assert_array_equal(view, image_to_array(msg))
    buf = np.frombuffer(msg.data, np.uint8)
    if ENCODINGS[encoding][1] == np.uint8:
        assert np.shares_memory(view, buf) and not view.flags.writeable  # bytes: nothing can write the frame
    else:
        assert not np.shares_memory(view, buf)  # 16-bit: byte order converted, always a copy
    assert not np.shares_memory(image_to_array(msg), buf)


def test_view_decode_feeds_opencv_and_the_converters():
    bgr = _sample("bgr8", h=6, w=9, seed=4)
    msg = _padded_msg(bgr, "bgr8", 5)
    view = image_to_bgr(msg, copy=False)
    assert np.shares_memory(view, np.frombuffer(msg.data, np.uint8))
    np.testing.assert_array_equal(cv2.medianBlur(view, 3), cv2.medianBlur(bgr, 3))
    np.testing.assert_array_equal(image_to_mono8(msg, copy=False), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY))
    mono = _sample("mono8", seed=5)
    mono_msg = _padded_msg(mono, "mono8", 0)
    assert np.shares_memory(image_to_mono8(mono_msg, copy=False), np.frombuffer(mono_msg.data, np.uint8))
    np.testing.assert_array_equal(image_to_mono8(mono_msg, copy=False), mono)
