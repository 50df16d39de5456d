"""Offscreen pictures of a recorded run: MuJoCo draws the robot posed from each state, the
markers of asim_viz.markers (CoM, CoP, support polygon, LIP and its plan, pushes) are added to
MuJoCo's scene, a caption is written onto the image. Free of ROS; scripts/render.py reads the
bag and writes the video.

OpenGL without a display: MuJoCo renders offscreen through EGL or OSMesa, chosen with the
environment variable MUJOCO_GL *before* mujoco is imported. :func:`choose_gl_backend` tries
them in a child process (a failed GL start can take the process down) and says which Debian
package is missing when none works. On a machine without a GPU, Mesa's software rasteriser
(llvmpipe) does the work: a few hundredths of a second per frame at 960 x 540 on an idle core.
"""
from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Iterable, List, Optional, Sequence, Tuple

import numpy as np

from asim_viz import markers as mk

NS = mk.NS

# What each backend needs on Debian 12 (bookworm), package by package.
GL_PACKAGES = {
    'egl': ('libegl1', 'libegl-mesa0', 'libgl1-mesa-dri'),
    'osmesa': ('libosmesa6',),
}
_PROBE = ('import mujoco\n'
          'ctx = mujoco.GLContext(16, 16)\n'
          'ctx.make_current()\n'
          'ctx.free()\n')


class GLUnavailable(RuntimeError):
    """No offscreen OpenGL backend works here; the message says what to install."""


def probe_gl_backend(backend: str, timeout: float = 60.0) -> Tuple[bool, str]:
    """(works, last error line) for MUJOCO_GL=backend, tried in a child process."""
    env = dict(os.environ, MUJOCO_GL=backend)
    env.pop('PYOPENGL_PLATFORM', None)
    try:
        done = subprocess.run([sys.executable, '-c', _PROBE], env=env, capture_output=True,
                              text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f'starting {backend} took more than {timeout:.0f} s'
    if done.returncode == 0:
        return True, ''
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return False, lines[-1] if lines else f'exit status {done.returncode}'


def choose_gl_backend(candidates: Sequence[str] = ('egl', 'osmesa')) -> str:
    """The first offscreen backend that works (MUJOCO_GL if the user set it, else EGL, then
    OSMesa); sets MUJOCO_GL for this process. Raises GLUnavailable naming the packages."""
    wanted = os.environ.get('MUJOCO_GL', '').strip().lower()
    order = [wanted] if wanted else list(candidates)
    errors = []
    for backend in order:
        ok, why = probe_gl_backend(backend)
        if ok:
            os.environ['MUJOCO_GL'] = backend
            if backend in ('egl', 'osmesa'):
                os.environ['PYOPENGL_PLATFORM'] = backend    # PyOpenGL must agree with MuJoCo
            return backend
        errors.append(f'  MUJOCO_GL={backend}: {why}')
    hints = []
    for backend in order:
        if backend in GL_PACKAGES:
            hints.append(f'  for {backend}: apt-get install {" ".join(GL_PACKAGES[backend])}')
    raise GLUnavailable(
        'no offscreen OpenGL backend works on this machine:\n' + '\n'.join(errors) + '\n'
        'Install one of them (Debian 12 package names; Mesa renders in software where there is '
        'no GPU):\n' + '\n'.join(hints or ['  set MUJOCO_GL to egl or osmesa']))


# --------------------------------------------------------------------------------------------
# Which state goes into which frame
# --------------------------------------------------------------------------------------------

def frame_count(duration_s: float, fps: float) -> int:
    """Frames of a video as long as the recording: round(duration * fps), at least one."""
    return max(1, int(round(duration_s * fps)))


def frame_time_ns(t0_ns: int, k: int, fps: float) -> int:
    return t0_ns + int(round(k * NS / fps))


class FramePicker:
    """Feeds on states in stamp order, hands out for frame k the newest state at or before
    t0 + k / fps (states arrive at 1 kHz, frames at tens of Hz). A state older than the last
    one is ignored (the sim repeats its first state while the graph connects)."""

    def __init__(self, fps: float):
        if not fps > 0:
            raise ValueError(f'fps must be > 0, got {fps}')
        self.fps = fps
        self.t0: Optional[int] = None
        self.last: Optional[int] = None
        self._previous = None          # (stamp, item)
        self.chosen: List[Tuple[int, object]] = []    # (stamp, item) per frame

    def _due(self) -> int:
        return frame_time_ns(self.t0, len(self.chosen), self.fps)

    def offer(self, stamp_ns: int, item) -> None:
        if self.t0 is None:
            self.t0 = stamp_ns
        if self.last is not None and stamp_ns < self.last:
            return
        while self._previous is not None and self._due() < stamp_ns:
            self.chosen.append(self._previous)
        if self._due() == stamp_ns:
            self.chosen.append((stamp_ns, item))
        self._previous = (stamp_ns, item)
        self.last = stamp_ns

    def finish(self) -> List[Tuple[int, object]]:
        """Frames for the whole recording: frame_count(last - first, fps) of them."""
        if self.t0 is None:
            return []
        n = frame_count((self.last - self.t0) / NS, self.fps)
        while len(self.chosen) < n:
            self.chosen.append(self._previous)
        del self.chosen[n:]
        return self.chosen


# --------------------------------------------------------------------------------------------
# Drawing
# --------------------------------------------------------------------------------------------

@dataclass
class View:
    """A side view of the x-z plane, following the foot along x."""
    distance: float = 5.6
    lookat_z: float = 1.55
    elevation: float = -8.0     # deg, slightly from above
    azimuth: float = 90.0       # deg: looking along +y, x to the right
    overlay_y: float = -0.2     # m: markers drawn this far in front of the robot's plane


class SceneMarkers:
    """Draws marker descriptions into a MuJoCo scene (an offscreen renderer's or a viewer's
    user scene), shifted by ``offset`` (to keep them in front of the robot in a side view), the
    namespaces of ``FRONT`` twice as far (so that the CoM stays visible in front of the LIP's
    see-through mass). Links and texts are left out: MuJoCo draws the robot itself, captions go
    onto images."""

    FRONT = ('com', 'cop', 'push')

    def __init__(self, scene, offset=(0.0, 0.0, 0.0)):
        import mujoco

        self._mj = mujoco
        self.scene = scene
        self.base_offset = np.asarray(offset, dtype=float)
        self.offset = self.base_offset

    def _new_geom(self):
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            return None
        g = scn.geoms[scn.ngeom]
        scn.ngeom += 1
        return g

    def _shift(self, p) -> np.ndarray:
        return np.asarray(p, dtype=float) + self.offset

    def _connector(self, kind, width: float, a, b, rgba) -> None:
        a, b = self._shift(a), self._shift(b)
        if np.linalg.norm(b - a) < 1e-9:
            return
        g = self._new_geom()
        if g is None:
            return
        mj = self._mj
        mj.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), np.eye(3).reshape(9),
                        np.asarray(rgba, dtype=np.float32))
        mj.mjv_connector(g, kind, width, a, b)

    def _shape(self, kind, size, pos, quat, rgba) -> None:
        g = self._new_geom()
        if g is None:
            return
        mat = np.zeros(9)
        self._mj.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
        self._mj.mjv_initGeom(g, kind, np.asarray(size, dtype=float), self._shift(pos), mat,
                              np.asarray(rgba, dtype=np.float32))

    def add(self, specs: Iterable[mk.MarkerSpec]) -> None:
        """Marker descriptions into the scene, as far as it has room."""
        gt = self._mj.mjtGeom
        for s in specs:
            self.offset = self.base_offset * (2.0 if s.ns in self.FRONT else 1.0)
            if s.kind == mk.SPHERE:
                self._shape(gt.mjGEOM_SPHERE, [0.5 * s.scale[0]] * 3, s.position, s.orientation,
                            s.colour)
            elif s.kind == mk.CYLINDER:
                self._shape(gt.mjGEOM_CYLINDER, [0.5 * s.scale[0], 0.5 * s.scale[0], 0.5 * s.scale[2]],
                            s.position, s.orientation, s.colour)
            elif s.kind in (mk.LINE_STRIP, mk.LINE_LIST):
                pairs = (zip(s.points[:-1], s.points[1:]) if s.kind == mk.LINE_STRIP
                         else zip(s.points[0::2], s.points[1::2]))
                for a, b in pairs:
                    self._connector(gt.mjGEOM_CAPSULE, 0.5 * s.scale[0], a, b, s.colour)
            elif s.kind == mk.ARROW and len(s.points) == 2:
                self._arrow(s)

    def _arrow(self, s: mk.MarkerSpec) -> None:
        """A shaft and a two-stroke head, all capsules, the head in the x-z plane (MuJoCo's
        own arrow geoms are drawn at a length that changed between versions)."""
        capsule = self._mj.mjtGeom.mjGEOM_CAPSULE
        tail, head = np.asarray(s.points[0], dtype=float), np.asarray(s.points[1], dtype=float)
        axis = head - tail
        length = float(np.linalg.norm(axis))
        if length < 1e-9:
            return
        axis /= length
        radius = 0.5 * s.scale[0]
        self._connector(capsule, radius, tail, head, s.colour)
        barb = min(s.scale[2], 0.5 * length)
        normal = np.cross(axis, [0.0, 1.0, 0.0])
        if np.linalg.norm(normal) < 1e-6:
            normal = np.array([1.0, 0.0, 0.0])
        normal /= np.linalg.norm(normal)
        for side in (1.0, -1.0):
            back = head - barb * (np.cos(0.5) * axis + side * np.sin(0.5) * normal)
            self._connector(capsule, radius, back, head, s.colour)


def render_model():
    """The robot's description with a sky and a checkered floor added for the pictures (only
    visual assets: bodies, joints and geoms are those of the one description)."""
    import mujoco

    from asim_description import robot

    spec = mujoco.MjSpec.from_file(str(robot.MODEL_PATH))
    sky = spec.add_texture()
    sky.name, sky.type = 'asim_sky', mujoco.mjtTexture.mjTEXTURE_SKYBOX
    sky.builtin, sky.width, sky.height = mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, 256, 256
    sky.rgb1, sky.rgb2 = [0.93, 0.95, 1.0], [0.72, 0.8, 0.9]
    floor = spec.add_texture()
    floor.name, floor.type = 'asim_floor', mujoco.mjtTexture.mjTEXTURE_2D
    floor.builtin, floor.width, floor.height = mujoco.mjtBuiltin.mjBUILTIN_CHECKER, 256, 256
    floor.rgb1, floor.rgb2 = [0.86, 0.86, 0.82], [0.76, 0.76, 0.72]
    material = spec.add_material()
    material.name = 'asim_floor'
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = 'asim_floor'
    material.texrepeat = [10, 10]     # 1 m squares on the 20 m ground
    spec.geom(robot.GROUND_GEOM).material = 'asim_floor'
    model = spec.compile()
    # MuJoCo's 4096-pixel shadow map costs a software renderer most of a frame, whatever the
    # picture's size; 1024 looks the same at these sizes and renders two to four times faster.
    model.vis.quality.shadowsize = 1024
    model.vis.headlight.ambient[:] = [0.25, 0.25, 0.25]
    model.vis.headlight.diffuse[:] = [0.3, 0.3, 0.3]
    return model


class SceneRenderer:
    """One offscreen MuJoCo renderer drawing states with their markers and a caption."""

    def __init__(self, width: int, height: int, style: mk.MarkerStyle, view: Optional[View] = None):
        import mujoco

        self._mj = mujoco
        self.kin = mk.RobotKinematics(render_model())
        self.model = self.kin.model
        # Room for the offscreen buffer (the model's default is 640 x 480).
        self.model.vis.global_.offwidth = max(int(self.model.vis.global_.offwidth), width)
        self.model.vis.global_.offheight = max(int(self.model.vis.global_.offheight), height)
        self.width, self.height = width, height
        self.view = view or View()
        self.style = style
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = self.view.distance
        self.camera.azimuth = self.view.azimuth
        self.camera.elevation = self.view.elevation
        self._font = None

    def close(self) -> None:
        self.renderer.close()

    # -- one frame ---------------------------------------------------------------------------
    def render(self, state: mk.StateView, plan: Optional[mk.PlanView] = None,
               pushes: Sequence[mk.PushView] = (), caption: str = '') -> np.ndarray:
        """An RGB image (height x width x 3, uint8) of the robot at ``state``."""
        specs = mk.build_markers(self.kin, state, plan, pushes, style=self.style)   # poses kin.data
        self.camera.lookat[:] = [state.foot[0], 0.0, self.view.lookat_z]
        self.renderer.update_scene(self.kin.data, camera=self.camera)
        SceneMarkers(self.renderer.scene, (0.0, self.view.overlay_y, 0.0)).add(specs)
        image = self.renderer.render()
        if caption:
            image = self.draw_caption(image, caption)
        return image

    def draw_caption(self, image: np.ndarray, caption: str) -> np.ndarray:
        from PIL import Image, ImageDraw, ImageFont

        size = max(12, self.height // 26)
        if self._font is None:
            try:
                self._font = ImageFont.load_default(size=size)
            except TypeError:         # Pillow without FreeType: the fixed bitmap font
                self._font = ImageFont.load_default()
        picture = Image.fromarray(image)
        draw = ImageDraw.Draw(picture)
        pad = size // 2
        draw.text((pad, pad), caption, fill=(20, 20, 20), font=self._font)
        # Legend along the bottom edge.
        x, y = pad, self.height - pad - size
        for name, colour in (('CoM', mk.COM_COLOUR), ('CoP', mk.COP_COLOUR),
                             ('LIP and its plan', mk.LIP_COLOUR), ('push', mk.PUSH_COLOUR)):
            rgb = tuple(int(255 * c) for c in colour[:3])
            draw.rectangle([x, y + size // 5, x + size * 3 // 5, y + size * 4 // 5], fill=rgb)
            x += size
            draw.text((x, y), name, fill=(20, 20, 20), font=self._font)
            x += int(draw.textlength(name, font=self._font)) + size
        return np.asarray(picture)


# --------------------------------------------------------------------------------------------
# Video
# --------------------------------------------------------------------------------------------

class VideoWriter:
    """H.264 MP4 (yuv420p, playable everywhere) through PyAV's bundled FFmpeg."""

    def __init__(self, path: os.PathLike | str, width: int, height: int, fps: float,
                 crf: int = 23):
        import av

        if width % 2 or height % 2:
            raise ValueError(f'H.264 needs an even width and height, got {width} x {height}')
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._container = av.open(str(self.path), mode='w')
        rate = Fraction(fps).limit_denominator(1001)
        self._stream = self._container.add_stream('libx264', rate=rate)
        self._stream.width, self._stream.height = width, height
        self._stream.pix_fmt = 'yuv420p'
        self._stream.options = {'crf': str(crf), 'preset': 'veryfast'}
        self._av = av
        self.frames = 0

    def write(self, image: np.ndarray) -> None:
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format='rgb24')
        for packet in self._stream.encode(frame):
            self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()


def video_info(path: os.PathLike | str) -> dict:
    """Frames (counted by decoding), size, frame rate and duration of a video file."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        frames = sum(1 for _ in container.decode(stream))
        rate = float(stream.average_rate) if stream.average_rate else 0.0
        return {'frames': frames, 'width': stream.codec_context.width,
                'height': stream.codec_context.height, 'fps': rate,
                'duration_s': frames / rate if rate else 0.0, 'codec': stream.codec_context.name}
