"""lane_following.frames: images, folders, videos and ROS 1 bags -> BGR frames; the recorded test data."""
from __future__ import annotations

import itertools
import json
import os
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest

from lane_following.frames import (
    Frame,
    FrameSourceError,
    Truncation,
    iter_frames,
    list_images,
    read_image,
    write_image_bag,
)
from lane_following.synth import RoadScene, render_road

REPO = Path(__file__).resolve().parents[2]
TEST_DATA = REPO / "test" / "data"
SHARED_DATA = Path(os.environ.get("LANE_FOLLOWING_DATA", str(REPO / ".." / "shared" / "data")))


def _img(seed, h=24, w=32):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _write_raw_bag(path, messages):
    """A bag of arbitrary messages: [(topic, msgtype, stamp_ns, msg)] via rosbags' writer."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    conns = {}
    with Writer(Path(path)) as writer:
        for topic, msgtype, ns, msg in messages:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], ns, store.serialize_ros1(msg, msgtype))
    return store


def _image_msg(store, stamp_ns, **fields):
    t = store.types
    header = t["std_msgs/msg/Header"](seq=0, stamp=t["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 10 ** 9, nanosec=stamp_ns % 10 ** 9), frame_id="cam")
    return t["sensor_msgs/msg/Image"](header=header, **fields)


def _store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC)


# ---- image files and folders ---------------------------------------------------

def test_single_image(tmp_path):
    img = _img(0)
    path = str(tmp_path / "a.png")
    cv2.imwrite(path, img)
    frames = list(iter_frames([path]))
    assert len(frames) == 1
    f = frames[0]
    assert isinstance(f, Frame) and f.source == path and f.index == 0 and f.stamp is None
    np.testing.assert_array_equal(f.image, img)


def test_grey_image_becomes_bgr(tmp_path):
    grey = _img(1)[:, :, 0]
    path = str(tmp_path / "g.png")
    cv2.imwrite(path, grey)
    image = read_image(path)
    assert image.shape == grey.shape + (3,)
    np.testing.assert_array_equal(image[:, :, 2], grey)


def test_folder_sorted_images_only(tmp_path):
    for name, seed in (("b.png", 2), ("a.jpg", 1), ("c.PNG", 3)):
        cv2.imwrite(str(tmp_path / name), _img(seed))
    (tmp_path / "notes.txt").write_text("not an image")
    (tmp_path / "sub.png").mkdir()  # a folder with an image name is skipped
    listed = list_images(str(tmp_path))
    assert [os.path.basename(p) for p in listed] == ["a.jpg", "b.png", "c.PNG"]
    frames = list(iter_frames([str(tmp_path)]))
    assert [f.index for f in frames] == [0, 1, 2]
    assert [os.path.basename(f.source) for f in frames] == ["a.jpg", "b.png", "c.PNG"]
    np.testing.assert_array_equal(frames[1].image, _img(2))


def test_loop_repeats_inputs(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / ("%d.png" % i)), _img(i))
    frames = list(itertools.islice(iter_frames([str(tmp_path)], loop=True), 7))
    assert [f.index for f in frames] == [0, 1, 2, 0, 1, 2, 0]
    np.testing.assert_array_equal(frames[3].image, frames[0].image)


def test_several_inputs_in_order(tmp_path):
    a, b = str(tmp_path / "a.png"), str(tmp_path / "b.png")
    cv2.imwrite(a, _img(5))
    cv2.imwrite(b, _img(6))
    assert [f.source for f in iter_frames([b, a])] == [b, a]


def test_missing_and_unknown_inputs_fail_at_call(tmp_path):
    missing = str(tmp_path / "nope.png")
    with pytest.raises(FrameSourceError, match="nope.png"):
        iter_frames([missing])
    other = tmp_path / "data.csv"
    other.write_text("1,2\n")
    with pytest.raises(FrameSourceError, match="data.csv"):
        iter_frames([str(other)])
    with pytest.raises(FrameSourceError):
        iter_frames([])
    with pytest.raises(FrameSourceError):
        list_images(missing)


def test_corrupt_image_and_empty_folder(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(FrameSourceError, match="bad.png"):
        list(iter_frames([str(bad)]))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FrameSourceError, match="no images"):
        list(iter_frames([str(empty)]))
    with pytest.raises(FrameSourceError):
        list(iter_frames([str(empty)], loop=True))  # no endless loop over nothing
    assert issubclass(FrameSourceError, ValueError)


# ---- video ---------------------------------------------------------------------

def test_video_frames(tmp_path):
    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    assert writer.isOpened()
    originals = []
    for i in range(5):
        img = np.zeros((48, 64, 3), np.uint8)
        img[:, : 10 * (i + 1)] = (30, 140, 220)
        originals.append(img)
        writer.write(img)
    writer.release()
    frames = list(iter_frames([path]))
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert all(f.image.shape == (48, 64, 3) and f.image.dtype == np.uint8 for f in frames)
    stamps = [f.stamp for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    for f, img in zip(frames, originals):
        assert np.abs(f.image.astype(int) - img).mean() < 8.0  # MJPG is lossy


def _mp4_atoms(data: bytes):
    out, i = [], 0
    while i + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[i:i + 8])
        size = struct.unpack(">Q", data[i + 8:i + 16])[0] if size == 1 else (size or len(data) - i)
        out.append((kind, data[i:i + size]))
        i += size
    return out


def _faststart(data: bytes) -> bytes:
    """ftyp + moov + mdat: the frame index first, as streamed mp4s (and cameras) write it, so that a file cut
    in its media data still opens.  OpenCV's writer puts moov last; moving it shifts every chunk offset."""
    top = _mp4_atoms(data)
    moov = bytearray(next(b for k, b in top if k == b"moov"))
    j = moov.find(b"stco")
    while j >= 0:
        for e in range(struct.unpack(">I", moov[j + 8:j + 12])[0]):
            o = j + 12 + 4 * e
            moov[o:o + 4] = struct.pack(">I", struct.unpack(">I", moov[o:o + 4])[0] + len(moov))
        j = moov.find(b"stco", j + 4)
    return b"".join(b for k, b in top if k == b"ftyp") + bytes(moov) + \
        b"".join(b for k, b in top if k not in (b"ftyp", b"moov"))


def _write_mp4(path: Path, n: int = 60) -> None:
    tmp = str(path) + ".tmp.mp4"
    writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (64, 48))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write mp4v")
    for i in range(n):
        img = np.zeros((48, 64, 3), np.uint8)
        img[:, : i + 1] = 200
        writer.write(img)
    writer.release()
    path.write_bytes(_faststart(Path(tmp).read_bytes()))
    os.remove(tmp)


def test_truncated_mp4_is_an_error_naming_frames_read_and_expected(tmp_path):
    whole = tmp_path / "whole.mp4"
    _write_mp4(whole)
    assert len(list(iter_frames([str(whole)]))) == 60  # the intact file: no complaint
    cut = tmp_path / "cut.mp4"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) * 3 // 4])
    with pytest.raises(FrameSourceError, match=r"cut.mp4: video truncated .*read (\d+) of 60 frames"):
        list(iter_frames([str(cut)]))
    seen = []
    frames = list(iter_frames([str(cut)], allow_truncated=True, on_truncated=seen.append))
    assert 0 < len(frames) < 59
    assert seen == [Truncation(str(cut), len(frames), 60)]


def test_truncated_avi_is_reported_too(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for i in range(30):
        writer.write(np.full((48, 64, 3), 8 * i, np.uint8))
    writer.release()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(FrameSourceError, match="of 30 frames"):
        list(iter_frames([str(path)]))
    assert 0 < len(list(iter_frames([str(path)], allow_truncated=True))) < 29


def test_corrupt_video(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(os.urandom(2000))
    with pytest.raises(FrameSourceError, match="bad.mp4"):
        list(iter_frames([str(bad)]))


# ---- bags ----------------------------------------------------------------------

def test_bag_round_trip_raw_and_compressed(tmp_path):
    imgs = [_img(i) for i in range(3)]
    stamps = [100.0 + i / 30.0 for i in range(3)]
    raw = str(tmp_path / "raw.bag")
    assert write_image_bag(raw, zip(stamps, imgs), compression="lz4") == 3
    png = str(tmp_path / "png.bag")
    write_image_bag(png, zip(stamps, imgs), topic="/cam/compressed", compressed="png", compression="none")
    for path in (raw, png):
        frames = list(iter_frames([path]))
        assert [f.index for f in frames] == [0, 1, 2]
        assert all(f.source == path for f in frames)
        np.testing.assert_allclose([f.stamp for f in frames], stamps, atol=1e-6)
        for f, img in zip(frames, imgs):
            np.testing.assert_array_equal(f.image, img)
    with pytest.raises(FrameSourceError, match="exists"):
        write_image_bag(raw, [])


def test_bag_mono_and_rgb_encodings_become_bgr(tmp_path):
    img = _img(7)
    path = str(tmp_path / "rgb.bag")
    write_image_bag(path, [(1.0, img[:, :, ::-1].copy())], encoding="rgb8")
    np.testing.assert_array_equal(next(iter_frames([path])).image, img)
    path = str(tmp_path / "mono.bag")
    write_image_bag(path, [(1.0, img[:, :, 0].copy())], encoding="mono8")
    np.testing.assert_array_equal(next(iter_frames([path])).image[:, :, 1], img[:, :, 0])


def test_bag_topic_selection(tmp_path):
    store = _store()
    img = _img(3)
    data = np.ascontiguousarray(img).reshape(-1)
    fields = dict(height=24, width=32, encoding="bgr8", is_bigendian=0, step=96, data=data)
    path = str(tmp_path / "two.bag")
    _write_raw_bag(path, [
        ("/a/image", "sensor_msgs/msg/Image", 5 * 10 ** 9, _image_msg(store, 5 * 10 ** 9, **fields)),
        ("/b/image", "sensor_msgs/msg/Image", 6 * 10 ** 9, _image_msg(store, 6 * 10 ** 9, **fields)),
        ("/chatter", "std_msgs/msg/String", 7 * 10 ** 9, store.types["std_msgs/msg/String"](data="hi")),
    ])
    with pytest.raises(FrameSourceError, match="several image topics"):
        list(iter_frames([path]))
    frames = list(iter_frames([path], topic="/b/image"))
    assert len(frames) == 1 and frames[0].stamp == 6.0
    with pytest.raises(FrameSourceError, match="no topic /c"):
        list(iter_frames([path], topic="/c"))
    with pytest.raises(FrameSourceError, match="not sensor_msgs"):
        list(iter_frames([path], topic="/chatter"))


def test_bag_zero_header_stamp_uses_record_time(tmp_path):
    store = _store()
    img = _img(4)
    msg = _image_msg(store, 0, height=24, width=32, encoding="bgr8", is_bigendian=0, step=96,
                     data=img.reshape(-1))
    path = str(tmp_path / "zero.bag")
    _write_raw_bag(path, [("/img", "sensor_msgs/msg/Image", 1500000000, msg)])
    assert next(iter_frames([path])).stamp == pytest.approx(1.5)


def test_bag_malformed_image_message(tmp_path):
    store = _store()
    msg = _image_msg(store, 10 ** 9, height=24, width=32, encoding="bgr8", is_bigendian=0, step=96,
                     data=np.zeros(100, np.uint8))  # far too short
    path = str(tmp_path / "short.bag")
    _write_raw_bag(path, [("/img", "sensor_msgs/msg/Image", 10 ** 9, msg)])
    with pytest.raises(FrameSourceError, match="short.bag.*message 0.*len\\(data\\)"):
        list(iter_frames([path]))


def test_bag_without_images_and_corrupt_bags(tmp_path):
    store = _store()
    path = str(tmp_path / "text.bag")
    _write_raw_bag(path, [("/chatter", "std_msgs/msg/String", 10 ** 9, store.types["std_msgs/msg/String"](data="x"))])
    with pytest.raises(FrameSourceError, match="no sensor_msgs/Image"):
        list(iter_frames([path]))
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + os.urandom(500))
    with pytest.raises(FrameSourceError, match="garbage.bag"):
        list(iter_frames([str(garbage)]))
    good = str(tmp_path / "good.bag")
    write_image_bag(good, [(1.0 + i, _img(i, 48, 64)) for i in range(4)], compression="none")
    blob = Path(good).read_bytes()
    truncated = tmp_path / "truncated.bag"
    truncated.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(FrameSourceError, match="truncated.bag"):
        list(iter_frames([str(truncated)]))


# ---- the recorded test data (test/data) ---------------------------------------

def test_recorded_test_bag_matches_its_sidecar():
    bag = TEST_DATA / "synthetic_frames.bag"
    sidecar = json.loads((TEST_DATA / "synthetic_frames.json").read_text())
    assert bag.stat().st_size < 3 * 10 ** 6
    frames = list(iter_frames([str(bag)], topic="/camera/image_raw"))
    assert len(frames) == len(sidecar["frames"]) >= 10
    stamps = np.array([f.stamp for f in frames])
    np.testing.assert_allclose(np.diff(stamps), 1.0 / 30.0, atol=1e-6)
    for frame, gt in zip(frames, sidecar["frames"]):
        assert frame.image.shape == (480, 640, 3)
        assert frame.stamp == pytest.approx(gt["stamp"], abs=1e-6)
        # The frame is exactly what synth renders for the recorded scene ...
        rendered = render_road(RoadScene(**gt["scene"]))
        np.testing.assert_array_equal(frame.image, rendered.image)
        # ... and the listed ground truth is that scene's.
        for row, cx, lx in zip(gt["rows"], gt["center_x"], gt["left_x"]):
            assert cx == pytest.approx(rendered.center_x[row], abs=1e-3)
            assert lx == pytest.approx(rendered.left_x[row], abs=1e-3)
            assert lx < cx < 640  # the left line is left of the centre


def test_make_test_data_is_deterministic(tmp_path):
    from lane_following.cli.main import main

    for sub in ("a", "b"):
        assert main(["make-test-data", "--out", str(tmp_path / sub), "--frames", "2"]) == 0
    for name in ("synthetic_frames.bag", "synthetic_frames.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    # The committed bag's first frames are the same bytes (regenerate with `lanefollow make-test-data`).
    ours = list(iter_frames([str(tmp_path / "a" / "synthetic_frames.bag")]))
    committed = list(itertools.islice(iter_frames([str(TEST_DATA / "synthetic_frames.bag")]), 2))
    for a, b in zip(ours, committed):
        np.testing.assert_array_equal(a.image, b.image)


# ---- real footage (optional) --------------------------------------------------

def test_real_clip_reads():
    clip = SHARED_DATA / "road_images" / "clips" / "solidWhiteRight.mp4"
    if not clip.is_file():
        pytest.skip("../shared/data/road_images is absent (real data is optional)")
    frames = list(itertools.islice(iter_frames([str(clip)]), 3))
    assert len(frames) == 3
    assert frames[0].image.shape == (540, 960, 3)
    assert frames[0].image.mean() > 20  # a real picture, not a black frame
