"""The sitl camera streamer: frames rendered from the World at capture, delivered after the delay."""

import time

import numpy as np

from sitl.scenario import Scenario
from sitl.world import World
from vision.sources import SitlSocketSource


def test_streamer_publishes_delayed_frames_with_boot_time_stamps():
    from sitl.camera.cli import CameraStreamer

    world = World(Scenario(), seed=3)
    st = CameraStreamer(world, "127.0.0.1", 0)
    src = SitlSocketSource("127.0.0.1", st.port, lambda us: us * 1e-6, clock=lambda: float(world.t_s) + 1.0)
    try:
        t0 = time.monotonic()
        while st.server.n_clients < 1 and time.monotonic() - t0 < 3:
            time.sleep(0.01)
        got = []
        for _ in range(int(1.0 / 0.01)):  # one simulated second in 10 ms steps
            world.step(0.01)
            st.hook(None, [])
            time.sleep(0.002)  # let the render worker run
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and len(got) < 15:
            f = src.read(0.2)
            if f is not None:
                got.append(f)
        rate = st.cam.rate_hz
        assert len(got) >= int(0.6 * rate), (len(got), st.skipped, st.render_errors)
        ids = [f.frame_id for f in got]
        assert ids == sorted(ids)
        caps = np.array([f.t_capture_s for f in got])
        assert np.all(np.diff(caps) > 0.5 / rate) and caps[0] >= 0.0
        assert got[0].image.shape == (st.cam.cam.height_px, st.cam.cam.width_px)
        assert st.render_errors == 0
    finally:
        src.close()
        st.close()


def test_frame_is_held_until_its_delivery_time():
    from sitl.camera.cli import CameraStreamer

    world = World(Scenario(), seed=4)
    st = CameraStreamer(world, "127.0.0.1", 0)
    try:
        st.hook(None, [])  # capture at t = 0
        time.sleep(0.3)  # rendered by now
        delay = st.cam.delay_s
        world.step(max(delay - 4 * st.cam.delay_jitter_s - 0.005, 0.001))
        st.hook(None, [])
        assert st.server.published == 0
        world.step(8 * st.cam.delay_jitter_s + 0.01)
        st.hook(None, [])
        assert st.server.published >= 1
    finally:
        st.close()
