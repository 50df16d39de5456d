"""Offscreen rendering helpers (ROS-free): which state goes into which frame, the OpenGL backend
choice and its advice, a rendered frame, and the video writer read back by PyAV."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from asim_viz import render as rd

NS = rd.NS


def test_frames_take_the_newest_state_at_or_before_their_time():
    picker = rd.FramePicker(30.0)
    for t in range(0, 10 * NS + 1, 1_000_000):          # 10 s of 1 kHz states
        picker.offer(t, t)
    frames = picker.finish()
    assert len(frames) == 300                           # as long as the recording
    for k, (stamp, item) in enumerate(frames):
        due = int(round(k * NS / 30.0))
        assert stamp == item and stamp <= due < stamp + 1_000_000


def test_frame_picker_ignores_repeats_and_older_states():
    picker = rd.FramePicker(10.0)
    for t in [0, 0, 0, 50_000_000, 40_000_000, 100_000_000, 150_000_000, 210_000_000, 300_000_000]:
        picker.offer(t, t)
    # frames at 0, 0.1 and 0.2 s of a 0.3 s recording
    assert [s for s, _ in picker.finish()] == [0, 100_000_000, 150_000_000]


def test_frame_count_of_short_recordings():
    assert rd.frame_count(0.0, 30) == 1
    assert rd.frame_count(10.0, 30) == 300
    assert rd.frame_count(10.0, 24) == 240
    picker = rd.FramePicker(30.0)
    picker.offer(5, 'only')
    assert picker.finish() == [(5, 'only')]
    assert rd.FramePicker(30.0).finish() == []
    with pytest.raises(ValueError):
        rd.FramePicker(0.0)


@pytest.fixture
def gl_env(monkeypatch):
    """Whatever choose_gl_backend sets in os.environ is undone after the test."""
    for name in ('MUJOCO_GL', 'PYOPENGL_PLATFORM'):
        monkeypatch.setenv(name, 'x')
        monkeypatch.delenv(name)
    return monkeypatch


def test_without_a_backend_the_message_names_the_debian_packages(gl_env):
    monkeypatch = gl_env
    monkeypatch.setattr(rd, 'probe_gl_backend', lambda backend: (False, f'{backend} failed'))
    with pytest.raises(rd.GLUnavailable) as info:
        rd.choose_gl_backend()
    text = str(info.value)
    assert 'MUJOCO_GL=egl: egl failed' in text and 'MUJOCO_GL=osmesa: osmesa failed' in text
    assert 'apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri' in text
    assert 'apt-get install libosmesa6' in text


def test_a_forced_backend_is_the_only_one_tried(gl_env):
    monkeypatch = gl_env
    tried = []
    monkeypatch.setenv('MUJOCO_GL', 'osmesa')
    monkeypatch.setattr(rd, 'probe_gl_backend', lambda b: (tried.append(b), (True, ''))[1])
    assert rd.choose_gl_backend() == 'osmesa'
    assert tried == ['osmesa']


@pytest.fixture(scope='module')
def gl_backend():
    """MuJoCo is already imported here without an offscreen backend: render in a child."""
    for backend in ('egl', 'osmesa'):
        if rd.probe_gl_backend(backend)[0]:
            return backend
    pytest.skip('no offscreen OpenGL backend on this machine (see render.GL_PACKAGES)')


RENDER_ONE = textwrap.dedent('''
    import json, sys
    import numpy as np
    from asim_viz import markers as mk
    from asim_viz import render as rd
    from asim_ros.config import yaml_parameters
    from asim_sim.simulation import BalancerSim, SimConfig
    rd.choose_gl_backend()
    sim = BalancerSim(SimConfig.from_parameters(yaml_parameters('sim')))
    gt = sim.ground_truth()
    state = mk.StateView(stamp_ns=10**9, foot=tuple(gt.foot), joints=tuple(sim.joint_positions()),
                         com=tuple(gt.com), cop_x=gt.cop_x, in_contact=True, fallen=False, episode=0)
    push = mk.PushView('link3', (40.0, 0.0, 0.0), (0.0, 0.0, 1.0), 10**9, 0.1, 4.0)
    from asim_ros.config import yaml_parameters
    r = rd.SceneRenderer(320, 240, style=mk.MarkerStyle.from_parameters(yaml_parameters('markers')))
    image = r.render(state, None, [push], caption='proposed  t = 1.00 s')
    np.save(sys.argv[1], image)
''')


def colour_mask(image, rgb, tol=60):
    return np.all(np.abs(image.astype(int) - np.array(rgb)) < tol, axis=2)


def test_a_rendered_frame_shows_the_robot_com_cop_and_push(tmp_path, gl_backend):
    out = tmp_path / 'frame.npy'
    env = {k: v for k, v in os.environ.items() if k != 'PYOPENGL_PLATFORM'}
    done = subprocess.run([sys.executable, '-c', RENDER_ONE, str(out)], capture_output=True, text=True,
                          timeout=120, env={**env, 'MUJOCO_GL': gl_backend})
    assert done.returncode == 0, done.stderr[-2000:]
    image = np.load(out)
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    # The trunk stands in the middle column; the sky is light blue above it.
    centre = image[:, 150:170]
    assert image[5, 5].tolist() != [0, 0, 0]
    assert np.std(centre.reshape(-1, 3), axis=0).max() > 20
    assert colour_mask(image, [217, 26, 26]).sum() > 5      # CoM (red)
    assert colour_mask(image, [255, 140, 0]).sum() > 5      # push arrow (orange)
    assert colour_mask(image, [26, 178, 51]).sum() > 2      # CoP or support polygon (green)


def test_video_written_and_read_back(tmp_path):
    pytest.importorskip('av')
    path = tmp_path / 'clip.mp4'
    writer = rd.VideoWriter(path, 64, 48, 24.0)
    for k in range(12):
        writer.write(np.full((48, 64, 3), 20 * k, dtype=np.uint8))
    writer.close()
    info = rd.video_info(path)
    assert (info['frames'], info['width'], info['height']) == (12, 64, 48)
    assert info['fps'] == pytest.approx(24.0)
    assert info['duration_s'] == pytest.approx(0.5)
    json.dumps(info)
    with pytest.raises(ValueError, match='even'):
        rd.VideoWriter(tmp_path / 'odd.mp4', 63, 48, 24.0)
