"""Before any work: can the map host every kind the build asks for? A map or scan too narrow
for the robot is refused at once, in one line, instead of failing after minutes of rendering.
Each kind says what it needs (``DatasetKind.room``) of a seeded dry sample of the build's own
goal set (``expert/feasibility.py``)."""

from __future__ import annotations

from ..errors import PanoError
from ..expert.feasibility import DrySample, RoomReport
from ..sim.navmap import NavMap
from .config import BuildConfig
from .kinds import kinds_for
from .world import STREAM_ROOM, goal_set, scene_and_map, seeded

ADVICE = "try a finer map resolution, or --robot FILE with a smaller base_diameter"


def shortfalls(config: BuildConfig, navmap: NavMap) -> dict[str, str]:
    """Why the map cannot host each kind of the build (kinds it can host are left out), on a
    map with room for the robot at all (``NavMap.require_room``)."""
    kinds = kinds_for(config)
    goals = [g.pose for g in goal_set(config, navmap)]
    sample = DrySample.draw(navmap, goals, seeded(config, STREAM_ROOM))
    return {k.name: why for k in kinds if (why := k.room(config, navmap, sample))}


def check_room(config: BuildConfig, navmap: NavMap, where: str) -> None:
    """Refuse (``PanoError``, one line) a map that cannot host every kind of the build: the
    areas, what falls short, and what to try. ``where``: the env or file."""
    navmap.require_room(where, config.robot)
    problems = shortfalls(config, navmap)
    if not problems:
        return
    report = RoomReport.of(navmap)
    by_reason: dict[str, list[str]] = {}
    for kind, reason in problems.items():
        by_reason.setdefault(reason, []).append(kind)
    reasons = "; ".join(f"{', '.join(ks)}: {r}" for r, ks in by_reason.items())
    raise PanoError(f"{where}: too narrow for a robot of {report.diameter:.2f} m diameter: "
                    f"{report.text()}; {reasons}; {ADVICE}")


def check_build(config: BuildConfig) -> None:
    """``check_room`` for a build's config, on its scene's map."""
    _, navmap = scene_and_map(config)
    check_room(config, navmap, config.source or config.env)
