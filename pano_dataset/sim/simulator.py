"""The pybullet simulator: a robot that moves in discrete actions and renders RGBD views.

pybullet runs headless (DIRECT). A box scene is one textured mesh body for rendering, an
imported mesh scan a body per material and chunk; collisions are checked by
``collision.py`` (pybullet shapes for boxes, the 1 cm grid for scans), never with a robot
body (it would be drawn in its own camera).
"""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import sys
from dataclasses import dataclass

import numpy as np

from ..errors import PanoError
from ..scenes import SceneLike
from ..scenes.mesh import export_obj
from ..scenes.spec import Scene
from .actions import Action
from .collision import COLLISION_KINDS, BoxCollider, GridCollider
from .navmap import RESOLUTION as GRID_RESOLUTION  # mesh scans collide with the map's grid
from .pose import Pose2D
from .robot import RobotConfig


@contextlib.contextmanager
def _quiet_stdout():
    """File descriptor 1 to /dev/null for a while: keeps what C libraries print off the user's
    terminal (and out of stdout that a command's output is read from)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


RENDERERS = ("auto", "tiny", "egl")
NEAR, FAR = 0.02, 100.0  # clip planes (m); depth outside the robot's range reads 0
COLLISION_SUBSTEP = 0.05  # forward moves are checked every 5 cm
PANORAMA_VIEWS = 8  # views of a goal panorama, 360/8 = 45 degrees apart (the paper's)
RESOLUTIONS = (16, 1024)  # smallest and largest square image side, in pixels


@dataclass(frozen=True)
class RGBD:
    """One camera frame: RGB (H, W, 3) uint8 and depth (H, W) uint16 millimetres (0 = none)."""

    rgb: np.ndarray
    depth: np.ndarray


@dataclass(frozen=True)
class StepResult:
    pose: Pose2D
    collided: bool


def gpu_present() -> bool:
    """True where an NVIDIA GPU device node exists (then EGL renders on the GPU)."""
    return os.path.exists("/dev/nvidia0")


def resolve_renderer(renderer: str) -> str:
    """``auto`` -> ``egl`` with a GPU, else ``tiny``; ``$PANO_RENDERER`` overrides ``auto``."""
    if renderer not in RENDERERS:
        raise PanoError(f"unknown renderer {renderer!r}; choose one of {', '.join(RENDERERS)}")
    if renderer == "auto":
        renderer = os.environ.get("PANO_RENDERER", "auto")
        if renderer not in RENDERERS:
            raise PanoError(f"PANO_RENDERER={renderer!r}; choose one of {', '.join(RENDERERS)}")
    if renderer == "auto":
        renderer = "egl" if gpu_present() else "tiny"
    return renderer


def check_resolution(resolution: int) -> int:
    """``resolution`` if it is an image side pano renders (``RESOLUTIONS``), else a
    ``PanoError``."""
    lo, hi = RESOLUTIONS
    if isinstance(resolution, bool) or not isinstance(resolution, int) or not (
            lo <= resolution <= hi):
        raise PanoError(f"--resolution must be an integer in [{lo}, {hi}], got {resolution!r}")
    return resolution


class Simulator:
    """A robot in a scene: ``reset(pose)``, ``step(action)``, ``render()``, ``panorama()``.

    Example::

        sim = Simulator(load_scene("house2"), resolution=128)
        sim.reset(Pose2D(2.0, 3.0, 0.0))
        result = sim.step(Action.FORWARD)   # result.collided, result.pose
        frame = sim.render()                # frame.rgb, frame.depth (mm)
    """

    def __init__(self, scene: SceneLike, robot: RobotConfig | None = None, resolution: int = 128,
                 renderer: str = "auto") -> None:
        with _quiet_stdout():  # pybullet's C code prints its build time and "argv[0]="
            import pybullet
            from pybullet_utils.bullet_client import BulletClient

            self.scene = scene
            self.robot = robot or RobotConfig()
            self.resolution = check_resolution(resolution)
            self.renderer = resolve_renderer(renderer)
            self._p = BulletClient(connection_mode=pybullet.DIRECT)
        p = self._p
        self._plugin = -1
        if self.renderer == "egl":
            egl = importlib.util.find_spec("eglRenderer")
            # the plugin must be loaded before any visual shape is created
            self._plugin = (p.loadPlugin(egl.origin, "_eglRendererPlugin") if egl and egl.origin
                            else -1)
            if self._plugin < 0:
                raise PanoError("the EGL renderer plugin could not be loaded; use renderer='tiny'")
        self._render_flag = (pybullet.ER_BULLET_HARDWARE_OPENGL if self.renderer == "egl"
                             else pybullet.ER_TINY_RENDERER)
        self._no_seg = pybullet.ER_NO_SEGMENTATION_MASK

        r = self.robot
        if isinstance(scene, Scene):
            objs, offset, bounds = [export_obj(scene)], (0.0, 0.0, 0.0), None
            self._collider = BoxCollider(p, scene.boxes_array(COLLISION_KINDS), r)
        else:
            objs, offset = [b.obj for b in scene.bodies], scene.visual_offset
            bounds = np.array([(b.lo, b.hi) for b in scene.bodies]) + offset
            self._collider = GridCollider(
                scene.occupancy(r.ground_clearance, r.height, GRID_RESOLUTION), r)
        self._bodies = [p.createMultiBody(0, -1, p.createVisualShape(
            pybullet.GEOM_MESH, fileName=str(obj)), basePosition=offset) for obj in objs]
        # TinyRenderer spends time on every body, in view or not, but skips transparent ones:
        # bodies whose bounding box is outside the view frustum are made transparent
        self.culling = bounds is not None and len(objs) > 1 and self.renderer == "tiny"
        if bounds is not None:
            lo, hi = bounds[:, 0], bounds[:, 1]
            pick = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], bool)
            self._corners = np.where(pick[None], hi[:, None], lo[:, None])  # (B, 8, 3)
        self._shown = np.ones(len(objs), bool)
        self._proj = p.computeProjectionMatrixFOV(r.fov_deg, 1.0, NEAR, FAR)
        self.pose = Pose2D(0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ life cycle
    def close(self) -> None:
        if self._p is not None:
            if self._plugin >= 0:
                self._p.unloadPlugin(self._plugin)
            self._p.disconnect()
            self._p = None

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # interpreter shutdown
            self.close()

    # ------------------------------------------------------------------ motion
    def collides(self, pose: Pose2D) -> bool:
        """True when the robot's cylinder at ``pose`` touches the scene."""
        return self._collider.collides(pose.x, pose.y)

    def reset(self, pose: Pose2D) -> None:
        """Place the robot; a pose that touches the scene is refused."""
        if self.collides(pose):
            raise ValueError(f"reset pose {pose} collides with the scene")
        self.pose = pose

    def step(self, action: Action | int) -> StepResult:
        """Apply one action. A forward move that would touch the scene is a collision: it is
        reported and the robot stays where it was."""
        action = Action(action)
        r = self.robot
        if action == Action.FORWARD:
            n = max(1, math.ceil(r.forward_step / COLLISION_SUBSTEP - 1e-9))
            for k in range(1, n + 1):
                if self.collides(self.pose.forward(r.forward_step * k / n)):
                    return StepResult(self.pose, True)
            self.pose = self.pose.forward(r.forward_step)
        elif action == Action.LEFT:
            self.pose = self.pose.turned(r.turn_step)
        elif action == Action.RIGHT:
            self.pose = self.pose.turned(-r.turn_step)
        # a round base turning in place never sweeps new space; STOP does nothing
        return StepResult(self.pose, False)

    # ------------------------------------------------------------------ rendering
    def render(self, pose: Pose2D | None = None) -> RGBD:
        """RGBD from the robot's camera at ``pose`` (default: the current pose)."""
        pose = pose or self.pose
        r, n = self.robot, self.resolution
        eye = [pose.x, pose.y, r.camera_height]
        target = [pose.x + math.cos(pose.yaw), pose.y + math.sin(pose.yaw), r.camera_height]
        view = self._p.computeViewMatrix(eye, target, [0, 0, 1])
        if self.culling:
            self._show(self._in_view(eye, pose.yaw))
        _, _, rgba, zbuf, _ = self._p.getCameraImage(
            n, n, view, self._proj, renderer=self._render_flag, flags=self._no_seg,
            shadow=0, lightDirection=[0.4, 0.3, 1.0], lightAmbientCoeff=0.6,
            lightDiffuseCoeff=0.45, lightSpecularCoeff=0.0)
        rgb = np.asarray(rgba, np.uint8).reshape(n, n, 4)[..., :3].copy()
        zbuf = np.asarray(zbuf, np.float64).reshape(n, n)
        depth = FAR * NEAR / (FAR - (FAR - NEAR) * zbuf)
        valid = (zbuf < 1.0) & (depth >= r.depth_min) & (depth <= r.depth_max)
        depth_mm = np.where(valid, np.rint(depth * 1000.0), 0).astype(np.uint16)
        return RGBD(rgb, depth_mm)

    def _in_view(self, eye: list[float], yaw: float) -> np.ndarray:
        """Bodies whose bounding box is not wholly outside one plane of the view frustum
        (widened by 2 degrees)."""
        f = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        left, up = np.array([-f[1], f[0], 0.0]), np.array([0.0, 0.0, 1.0])
        t = math.tan(math.radians(self.robot.fov_deg / 2 + 2))
        planes = np.stack([f, t * f - left, t * f + left, t * f - up, t * f + up])
        side = (self._corners - np.asarray(eye)) @ planes.T  # (B, 8, 5)
        return (side.max(axis=1) >= 0).all(axis=1)

    def _show(self, visible: np.ndarray) -> None:
        for k in np.flatnonzero(visible != self._shown):
            self._p.changeVisualShape(self._bodies[k], -1,
                                      rgbaColor=[1, 1, 1, 1.0 if visible[k] else 0.0])
        self._shown = visible

    def panorama(self, pose: Pose2D | None = None, views: int = PANORAMA_VIEWS) -> list[RGBD]:
        """``views`` frames at the pose (see ``panorama_poses``)."""
        return [self.render(p) for p in panorama_poses(pose or self.pose, views)]


def panorama_poses(pose: Pose2D, views: int = PANORAMA_VIEWS) -> list[Pose2D]:
    """The first view at the pose's heading, then every 360/views degrees counter-clockwise
    (8 views: 45 degrees apart, as the paper's goal panoramas)."""
    return [pose.turned(2 * math.pi * k / views) for k in range(views)]
