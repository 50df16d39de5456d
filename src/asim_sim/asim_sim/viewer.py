"""MuJoCo's interactive viewer on the running simulation (``scripts/run.sh --viewer``).

The viewer runs in its own thread (``mujoco.viewer.launch_passive``); the sim hands it the current
state at most ``rate`` times a second of wall time, with the CoM, the CoP and an active push drawn
into the viewer's user scene. Physics is untouched: the viewer shows the sim's own model and data.
Mouse perturbations in the viewer are not applied (the sim clears applied forces every step);
push the robot with scripts/push.sh. Drawing costs CPU: with software OpenGL (no GPU) on a busy
machine the realtime loop falls behind while the window is open.

Without a display (neither DISPLAY nor WAYLAND_DISPLAY set) or when the window cannot be opened,
:func:`open_viewer` returns the reason instead of a viewer, and the sim runs headless.
"""
from __future__ import annotations

import os
import time
from typing import Optional, Tuple

from asim_ros.config import yaml_parameters
from asim_viz import markers as mk


def display_problem() -> str:
    """Why no window can be opened here, or '' when a display is set."""
    if os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY'):
        return ''
    return ('no display: neither DISPLAY nor WAYLAND_DISPLAY is set (a headless machine, or an '
            'ssh session without -X); running without the viewer. Render the recorded bag '
            'instead: scripts/render.py BAG -o run.mp4')


class LiveViewer:
    def __init__(self, handle, model, data, rate: float = 60.0):
        self.handle = handle
        self.model = model
        self.data = data
        self.period = 1.0 / rate
        self._next = 0.0
        self.style = mk.MarkerStyle.from_parameters(yaml_parameters('markers'))
        self.closed = False

    def maybe_sync(self, gt, push=None) -> None:
        """Show the sim's data (already at the new state) if a refresh is due; ``push`` is the
        sim's active push (asim_sim.simulation.Push) or None."""
        if self.closed:
            return
        now = time.monotonic()
        if now < self._next:
            return
        self._next = now + self.period
        if not self.handle.is_running():
            self.closed = True        # the user closed the window; the sim goes on
            return
        from asim_viz.render import SceneMarkers

        specs = [mk.MarkerSpec('com', 0, mk.SPHERE, (float(gt.com[0]), 0.0, float(gt.com[1])),
                               scale=(2 * self.style.com_radius,) * 3, colour=mk.COM_COLOUR)]
        if gt.in_contact and gt.cop_x == gt.cop_x:
            specs.append(mk.MarkerSpec('cop', 0, mk.CYLINDER, (float(gt.cop_x), 0.0, float(gt.foot[1]) + 0.005),
                                       scale=(2 * self.style.cop_radius, 2 * self.style.cop_radius, 0.01),
                                       colour=mk.COP_COLOUR))
        if push is not None and gt.push_active:
            import numpy as np

            b = push.body_id
            head = self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ push.point
            force = np.asarray(push.force, dtype=float)
            tail = head - self.style.push_scale * force
            d = 2.5 * self.style.line_width
            specs.append(mk.MarkerSpec('push', 0, mk.ARROW, scale=(d, 2.2 * d, 3 * d),
                                       colour=mk.PUSH_COLOUR, points=[tuple(tail), tuple(head)]))
        with self.handle.lock():
            scene = self.handle.user_scn
            scene.ngeom = 0
            SceneMarkers(scene, (0.0, -0.15, 0.0)).add(specs)
        self.handle.sync()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            try:
                self.handle.close()
                # Let the viewer's thread take its window down before the process ends: GLFW
                # terminating under it makes X abort the process midway (GLXBadDrawable).
                give_up = time.monotonic() + 3.0
                while self.handle.is_running() and time.monotonic() < give_up:
                    time.sleep(0.02)
                time.sleep(0.2)
            except Exception:   # noqa: BLE001  (closing a window that is already gone)
                pass


def open_viewer(model, data) -> Tuple[Optional[LiveViewer], str]:
    """(viewer, '') or (None, why not)."""
    problem = display_problem()
    if problem:
        return None, problem
    try:
        import mujoco.viewer

        handle = mujoco.viewer.launch_passive(model, data, show_left_ui=False, show_right_ui=False)
    except Exception as exc:   # noqa: BLE001  (no GL on the display, glfw missing, ...)
        return None, f'could not open the MuJoCo viewer ({exc}); running without it'
    from asim_viz.render import View

    view = View()
    with handle.lock():     # the side view of the rendered videos; the mouse can change it
        handle.cam.lookat[:] = [0.0, 0.0, view.lookat_z]
        handle.cam.distance = view.distance
        handle.cam.azimuth = view.azimuth
        handle.cam.elevation = view.elevation
    return LiveViewer(handle, model, data), ''
