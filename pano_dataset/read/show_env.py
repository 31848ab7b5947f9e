"""Pictures of an environment: the top-down navigation map with rooms and doors, and a grid
of sample RGB and depth views taken at marked poses; for an imported one, what was found in
the file (its floors), so that an import can be checked before building."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..build.config import BuildConfig, preset_values
from ..build.room import shortfalls
from ..expert.feasibility import RoomReport
from ..scenes import SceneLike
from ..sim.navmap import NavMap
from ..sim.pose import Pose2D
from ..sim.robot import RobotConfig
from ..sim.simulator import Simulator


def describe(scene: SceneLike) -> list[str]:
    """Lines about the scene: its caption, source and hash, and a mesh's floors."""
    lines = [scene.caption, f"scene sha256 {scene.sha256}"]
    if scene.source is not None:
        lines.append(f"source {scene.source['path']} (sha256 {scene.source['sha256'][:16]})")
    for k, floor in enumerate(getattr(scene, "floors", [])):
        mark = "  <- chosen" if floor == scene.floor else ""
        lines.append(f"floor {k}: z = {floor.z:.2f} m, {floor.area:.1f} m² level{mark}")
    return lines


MAP_COLOURS = {  # map_image's cells, and show's legend
    "blocked": (40, 40, 40),
    "too near": (190, 190, 190),  # open floor where the robot's centre does not fit
    "fits, cut off": (215, 150, 235),  # where it fits, outside the largest region
    "largest region": (245, 245, 240),  # where every pose of a build is drawn
}


def map_image(navmap: NavMap) -> np.ndarray:
    """RGB picture of the map, row 0 at the top (highest y), in ``MAP_COLOURS``: blocked,
    open floor where the robot's centre does not fit (its footprint would touch something),
    where it fits but cut off from the largest region, and the largest region."""
    img = np.full((*navmap.shape, 3), MAP_COLOURS["too near"], np.uint8)
    img[navmap.blocked] = MAP_COLOURS["blocked"]
    img[navmap.fits] = MAP_COLOURS["fits, cut off"]
    img[navmap.free] = MAP_COLOURS["largest region"]
    return img[::-1]


def room_lines(navmap: NavMap, env: str, seed: int = 0) -> list[str]:
    """Lines about the room the map leaves the robot: the areas, and what a default build of
    ``env`` could not host (``build/room.py``: its goal set, seeded by ``seed``)."""
    config = BuildConfig(env=env, scene_sha256="", seed=seed, **preset_values("default", env))
    problems = shortfalls(config, navmap)
    verdict = "; ".join(f"{kind}: {why}" for kind, why in problems.items())
    return [f"room: {RoomReport.of(navmap).text()}",
            f"a default build: {'refused, ' + verdict if verdict else 'every kind fits'}"]


def show_env(scene: SceneLike, out: Path, robot: RobotConfig | None = None, resolution: int = 128,
             views: int = 8, seed: int = 0, renderer: str = "auto",
             log: Callable[[str], None] = print) -> Path:
    """Write ``out`` (PNG): the map (where the robot fits) with rooms, doors and view poses,
    and the views' RGBD; ``log`` the room it leaves the robot first."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = robot or RobotConfig()
    navmap = NavMap.from_scene(scene, robot)
    navmap.require_room(scene.source["path"] if scene.source else scene.name, robot)
    for line in room_lines(navmap, scene.name, seed):
        log(line)
    rng = np.random.default_rng(seed)
    poses = _spread_poses(navmap, rng, views)
    with Simulator(scene, robot, resolution=resolution, renderer=renderer) as sim:
        frames = [sim.render(p) for p in poses]

    cols = min(4, views)
    rows = math.ceil(views / cols)
    x0, y0 = navmap.origin
    h, w = navmap.shape
    extent = (x0, x0 + w * navmap.resolution, y0, y0 + h * navmap.resolution)
    map_w = 7.0 * min(2.2, max(1.0, (extent[1] - extent[0]) / (extent[3] - extent[2])))
    fig = plt.figure(figsize=(map_w + 2.0 * cols, max(6.0, 2.0 * rows * 2)), dpi=110)
    grid = fig.add_gridspec(2 * rows, cols + 1, width_ratios=[map_w / 2.0] + [1.0] * cols)
    ax = fig.add_subplot(grid[:, 0])
    ax.imshow(map_image(navmap), extent=extent, interpolation="nearest")
    for k, room in enumerate(scene.rooms):
        rx0, ry0, rx1, ry1 = room.interior
        color = plt.cm.tab20(k % 20)
        ax.add_patch(plt.Rectangle((rx0, ry0), rx1 - rx0, ry1 - ry0, fill=True, alpha=0.18,
                                   color=color, lw=0))
        label = room.name.replace("room ", "R").replace("corridor ", "C")
        ax.text((rx0 + rx1) / 2, (ry0 + ry1) / 2, label, ha="center", va="center", fontsize=7,
                color="0.2", bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 1})
    for d in scene.doors:
        dx, dy = (d.width / 2, 0) if d.axis == "x" else (0, d.width / 2)
        ax.plot([d.center[0] - dx, d.center[0] + dx], [d.center[1] - dy, d.center[1] + dy],
                color="tab:orange" if d.width < 1.0 else "tab:green", lw=3, solid_capstyle="butt")
    for k, p in enumerate(poses):
        ax.annotate("", xy=(p.x + 0.6 * math.cos(p.yaw), p.y + 0.6 * math.sin(p.yaw)),
                    xytext=(p.x, p.y),
                    arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 1.5})
        ax.text(p.x, p.y, str(k), color="tab:red", fontsize=8, ha="right", va="top")
    areas = {"too near": navmap.open_area - navmap.fit_area,
             "fits, cut off": navmap.fit_area - navmap.free_area,
             "largest region": navmap.free_area}
    ax.legend(handles=[plt.Rectangle((0, 0), 1, 1, color=np.array(MAP_COLOURS[k]) / 255,
                                     label=f"{k} {a:.2f} m²") for k, a in areas.items()],
              title=f"open floor {navmap.open_area:.1f} m², for the centre of a "
                    f"{robot.base_diameter} m robot:", fontsize=7, title_fontsize=7,
              loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, frameon=False)
    ax.set_title(scene.caption, fontsize=9, wrap=True)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    for k, f in enumerate(frames):
        r, c = divmod(k, cols)
        a = fig.add_subplot(grid[2 * r, c + 1])
        a.imshow(f.rgb)
        a.set_title(f"view {k}", fontsize=8)
        a.axis("off")
        a = fig.add_subplot(grid[2 * r + 1, c + 1])
        a.imshow(f.depth, cmap="viridis", vmin=0, vmax=robot.depth_max * 1000 * 0.6)
        a.axis("off")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")  # the legend below the map included
    plt.close(fig)
    return out


def _spread_poses(navmap: NavMap, rng: np.random.Generator, n: int) -> list[Pose2D]:
    """``n`` free poses far apart, away from walls, each facing its longest free view."""
    cands = navmap.sample_poses(rng, max(50 * n, 200))
    roomy = [p for p in cands if navmap.clearance_at(p.x, p.y) >= navmap.robot_radius + 0.25]
    cands = roomy if len(roomy) >= n else cands
    xy = np.array([(p.x, p.y) for p in cands])
    chosen = [0]
    dist = np.linalg.norm(xy - xy[0], axis=1)
    while len(chosen) < n:
        k = int(np.argmax(dist))
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(xy - xy[k], axis=1))
    return [Pose2D(cands[k].x, cands[k].y, _open_heading(navmap, cands[k])) for k in chosen]


def _open_heading(navmap: NavMap, pose: Pose2D, rays: int = 24, reach: float = 8.0) -> float:
    """The heading (of ``rays`` evenly spaced) along which free space reaches farthest."""
    best, best_len = pose.yaw, -1.0
    steps = np.linspace(0.0, reach, int(reach / 0.05))
    for k in range(rays):
        yaw = pose.yaw + 2 * math.pi * k / rays
        xs, ys = pose.x + steps * math.cos(yaw), pose.y + steps * math.sin(yaw)
        free = [navmap.is_free(x, y) for x, y in zip(xs, ys, strict=True)]
        length = steps[np.argmin(free)] if not all(free) else reach
        if length > best_len:
            best, best_len = yaw, length
    return best
