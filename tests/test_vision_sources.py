"""Camera sources: the sitl socket protocol end to end, VideoCapture files/devices, bad input."""

import socket
import struct
import threading
import time

import cv2
import numpy as np
import pytest

from sitl.camera.server import HEADER as SERVER_HEADER, FrameServer, encode_frame
from vision.sources import HEADER as CLIENT_HEADER, CameraSourceError, SitlSocketSource, VideoCaptureSource


def test_header_layouts_agree_and_are_32_bytes():
    assert SERVER_HEADER.format == CLIENT_HEADER.format and SERVER_HEADER.size == 32
    msg = encode_frame(9, 123456789, np.zeros((4, 6), np.uint8))
    magic, ver, hlen, fid, t_us, w, h, enc, plen = CLIENT_HEADER.unpack(msg[:32])
    assert (magic, ver, hlen, fid, t_us, w, h, enc, plen) == (b"PLCM", 1, 32, 9, 123456789, 6, 4, 1, 24)


def _wait(pred, timeout=3.0):
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timeout")
        time.sleep(0.005)


def test_roundtrip_over_tcp_with_time_mapping_and_future_drop():
    now = [100.0]
    boot_offset = 95.0  # companion = boot + 95 s (what TIMESYNC would say)
    with FrameServer("127.0.0.1", 0) as srv:
        src = SitlSocketSource("127.0.0.1", srv.port, lambda us: us * 1e-6 + boot_offset, clock=lambda: now[0],
                               expected_size=(752, 480))
        try:
            _wait(lambda: srv.n_clients == 1)
            img = (np.arange(480 * 752) % 251).astype(np.uint8).reshape(480, 752)
            srv.publish(1, 4_960_000, img)  # captured at companion 99.96 s: fine
            f = src.read(2.0)
            assert f is not None and f.frame_id == 1 and f.t_capture_s == pytest.approx(99.96)
            assert np.array_equal(f.image, img)
            srv.publish(2, 6_000_000, img)  # stamped at companion 101 s, the clock says 100: future
            assert src.read(2.0) is None and src.stats.dropped_future == 1
            srv.publish(3, 4_970_000, np.zeros((240, 376), np.uint8))  # wrong size for this camera
            assert src.read(2.0) is None and src.stats.dropped_bad_size == 1
            assert src.read(0.05) is None  # nothing queued: timeout, not an error
            assert src.stats.protocol_errors == 0 and src.stats.frames == 1
        finally:
            src.close()


def test_unmapped_time_dropped():
    with FrameServer("127.0.0.1", 0) as srv:
        src = SitlSocketSource("127.0.0.1", srv.port, lambda us: None)
        try:
            _wait(lambda: srv.n_clients == 1)
            srv.publish(1, 1000, np.zeros((8, 8), np.uint8))
            assert src.read(2.0) is None and src.stats.dropped_unmapped_time == 1
        finally:
            src.close()


def test_garbage_stream_is_a_counted_protocol_error_then_reconnects():
    ls = socket.socket()
    ls.bind(("127.0.0.1", 0))
    ls.listen(2)
    port = ls.getsockname()[1]
    conns = []

    def serve():
        for i in range(2):
            c, _ = ls.accept()
            conns.append(c)
            if i == 0:
                c.sendall(b"JUNK" + bytes(60))
            else:
                c.sendall(encode_frame(5, 1000, np.full((3, 3), 7, np.uint8)))

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    src = SitlSocketSource("127.0.0.1", port, lambda us: 0.0, clock=lambda: 1.0)
    try:
        assert src.read(2.0) is None and src.stats.protocol_errors == 1
        f = src.read(2.0)  # reconnects and reads the good frame
        assert f is not None and f.frame_id == 5 and src.stats.reconnects == 1
    finally:
        src.close()
        th.join(2.0)
        for c in conns:
            c.close()
        ls.close()


def test_version_mismatch_is_rejected():
    ls = socket.socket()
    ls.bind(("127.0.0.1", 0))
    ls.listen(1)
    port = ls.getsockname()[1]

    def serve():
        c, _ = ls.accept()
        msg = bytearray(encode_frame(1, 0, np.zeros((2, 2), np.uint8)))
        msg[4:6] = struct.pack("<H", 99)
        c.sendall(bytes(msg))
        time.sleep(0.2)
        c.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    src = SitlSocketSource("127.0.0.1", port, lambda us: 0.0, clock=lambda: 1.0)
    try:
        assert src.read(2.0) is None and src.stats.protocol_errors == 1
    finally:
        src.close()
        th.join(2.0)
        ls.close()


def test_missing_server_device_or_file_is_a_clear_error(tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now
    with pytest.raises(CameraSourceError, match=f"127.0.0.1:{port}"):
        SitlSocketSource("127.0.0.1", port, lambda us: 0.0, connect_timeout_s=0.5)
    with pytest.raises(CameraSourceError, match="/dev/video97"):
        VideoCaptureSource("/dev/video97")
    with pytest.raises(CameraSourceError, match="does not exist"):
        VideoCaptureSource(str(tmp_path / "none.avi"))


def test_video_file_frames_grey_stamped_with_fixed_delay(tmp_path):
    path = str(tmp_path / "clip.avi")
    vw = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (64, 48))
    if not vw.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG avi files")  # environment, not behaviour
    for i in range(5):
        vw.write(np.full((48, 64, 3), 40 * i, np.uint8))
    vw.release()
    clock = iter(np.arange(10.0, 20.0, 0.05))
    src = VideoCaptureSource(path, clock=lambda: float(next(clock)), fixed_delay_s=0.04, expected_size=(64, 48))
    frames = []
    while not src.eof:
        f = src.read()
        if f is not None:
            frames.append(f)
    src.close()
    assert len(frames) == 5 and frames[0].image.ndim == 2 and frames[0].image.dtype == np.uint8
    assert frames[0].t_capture_s == pytest.approx(10.0 - 0.04)
    assert [f.frame_id for f in frames] == [1, 2, 3, 4, 5]
    src2 = VideoCaptureSource(path, fixed_delay_s=0.0, expected_size=(640, 480))
    assert src2.read() is None and src2.stats.dropped_bad_size == 1
    src2.close()
