"""A held-out environment to import: an office floor as a ROS map_server map (PGM + YAML),
the kind of map a robot's SLAM gives, for the pipeline off the built-in stand-ins.

    python pipelines/office_map.py --out maps          # writes maps/office.pgm, maps/office.yaml
    python pipelines/reproduce.py --env maps/office.yaml

12 m x 7.4 m at 5 cm: a 1.4 m corridor along the middle, three rooms on each side (3.8 m x
2.8 m) through 0.9 m doors, desks and cabinets (occupied cells: extruded to full-height boxes
like the walls) in the rooms, an unknown margin outside.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

RESOLUTION = 0.05  # metres per pixel
FREE, OCCUPIED, UNKNOWN = 254, 0, 205  # map_server's trinary values


def office() -> np.ndarray:
    """The map image, row 0 at the top (as map_server's images)."""
    m = lambda metres: round(metres / RESOLUTION)  # noqa: E731
    wall, room_w, room_h, corridor, door = m(0.1), m(3.8), m(2.8), m(1.4), m(0.9)
    width = 3 * room_w + 4 * wall
    height = 2 * room_h + corridor + 4 * wall
    img = np.full((height + 2 * m(0.5), width + 2 * m(0.5)), UNKNOWN, np.uint8)
    y0, x0 = m(0.5), m(0.5)
    img[y0:y0 + height, x0:x0 + width] = OCCUPIED
    top, mid = y0 + wall, y0 + 2 * wall + room_h
    bottom = mid + corridor + wall
    img[mid:mid + corridor, x0 + wall:x0 + width - wall] = FREE  # the corridor
    rng = np.random.default_rng(7)
    for k in range(3):
        left = x0 + wall + k * (room_w + wall)
        for r0, door_row in ((top, mid - wall), (bottom, bottom - wall)):
            img[r0:r0 + room_h, left:left + room_w] = FREE
            d = left + room_w // 2 - door // 2 + int(rng.integers(-m(1.0), m(1.0)))
            img[door_row:door_row + wall, d:d + door] = FREE  # the room's door
            # a desk against the far wall and a cabinet in a corner, placed per room
            far = r0 if r0 == top else r0 + room_h - m(0.7)
            dx = left + int(rng.integers(m(0.3), room_w - m(1.7)))
            img[far:far + m(0.7), dx:dx + m(1.4)] = OCCUPIED
            cab = left if k % 2 else left + room_w - m(0.5)
            near = r0 + room_h - m(0.5) if r0 == top else r0
            img[near:near + m(0.5), cab:cab + m(0.5)] = OCCUPIED
    return img


def write(folder: Path, name: str = "office") -> Path:
    """The map as ``<folder>/<name>.pgm`` and its YAML; returns the YAML's path."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / f"{name}.pgm"), office())
    path = folder / f"{name}.yaml"
    path.write_text(f"image: {name}.pgm\nresolution: {RESOLUTION}\norigin: [0.0, 0.0, 0.0]\n"
                    "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n")
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("maps"))
    args = p.parse_args(argv)
    print(write(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
