"""Procedural textures: small repeatable RGB tiles, packed into one atlas per scene.

TinyRenderer draws one texture per body, and every body costs render time, so a scene is one
mesh whose UVs point into a single atlas image rather than a body per texture.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

TILE = 128  # pixels per tile side
PATTERNS = ("paint", "stripes", "wallpaper", "planks", "tiles", "carpet", "wood", "fabric",
            "picture", "ceiling")


@dataclass(frozen=True)
class Material:
    """A texture recipe: pattern name, base hue (0..1) and the seed of its details."""

    name: str
    pattern: str
    hue: float
    seed: int

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS:
            raise ValueError(f"unknown texture pattern {self.pattern!r}")

    def to_dict(self) -> dict:
        return {"name": self.name, "pattern": self.pattern, "hue": round(self.hue, 6),
                "seed": self.seed}


def _rgb(h: float, s: float, v: float) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(h % 1.0, s, v), dtype=np.float32)


def _smooth_noise(rng: np.random.Generator, cells: int) -> np.ndarray:
    """Tileable value noise in [0, 1] at TILE x TILE from a cells x cells lattice."""
    lattice = rng.random((cells, cells)).astype(np.float32)
    t = np.arange(TILE, dtype=np.float32) * cells / TILE
    i0 = np.floor(t).astype(int)
    f = t - i0
    f = f * f * (3 - 2 * f)
    i1 = (i0 + 1) % cells
    rows = lattice[i0] * (1 - f)[:, None] + lattice[i1] * f[:, None]
    return rows[:, i0] * (1 - f)[None, :] + rows[:, i1] * f[None, :]


def render_tile(material: Material) -> np.ndarray:
    """The material's TILE x TILE x 3 uint8 texture; the same recipe gives the same pixels."""
    rng = np.random.default_rng(material.seed)
    h = material.hue
    yy, xx = np.mgrid[0:TILE, 0:TILE].astype(np.float32) / TILE
    p = material.pattern
    if p == "paint":
        base = _rgb(h, 0.25 + 0.2 * rng.random(), 0.75 + 0.15 * rng.random())
        img = base * (0.92 + 0.08 * _smooth_noise(rng, 8))[..., None]
    elif p == "stripes":
        a, b = _rgb(h, 0.35, 0.85), _rgb(h + 0.05, 0.5, 0.6)
        n = int(rng.integers(4, 9))
        img = np.where((np.floor(xx * n) % 2 == 0)[..., None], a, b)
    elif p == "wallpaper":
        a, b = _rgb(h, 0.2, 0.9), _rgb(h + 0.5, 0.6, 0.55)
        n = int(rng.integers(3, 7))
        d = np.abs((xx * n) % 1 - 0.5) + np.abs((yy * n) % 1 - 0.5)
        img = np.where((d < 0.22)[..., None], b, a)
    elif p == "planks":
        base = _rgb(0.08 + 0.04 * (h - 0.5), 0.55, 0.55 + 0.2 * rng.random())
        n = int(rng.integers(4, 7))
        plank = np.floor(yy * n).astype(int)
        shade = 0.8 + 0.25 * rng.random(n)[plank]
        grain = 0.9 + 0.1 * np.sin(xx * 40 + 6 * _smooth_noise(rng, 4))
        img = base * (shade * grain)[..., None]
        img[(yy * n) % 1 < 0.04] *= 0.5
    elif p == "tiles":
        a, b = _rgb(h, 0.15, 0.9), _rgb(h, 0.4, 0.65)
        n = int(rng.integers(2, 5))
        checker = (np.floor(xx * n) + np.floor(yy * n)) % 2 == 0
        img = np.where(checker[..., None], a, b)
        grout = ((xx * n) % 1 < 0.05) | ((yy * n) % 1 < 0.05)
        img[grout] = 0.35
    elif p == "carpet":
        base = _rgb(h, 0.45, 0.5)
        img = base * (0.75 + 0.25 * _smooth_noise(rng, 32) + 0.1 * rng.random((TILE, TILE)))[
            ..., None]
    elif p == "wood":
        base = _rgb(0.07 + 0.3 * (h - 0.5) * 0.2, 0.6, 0.45 + 0.3 * rng.random())
        img = base * (0.85 + 0.15 * np.sin(yy * 60 + 8 * _smooth_noise(rng, 4)))[..., None]
    elif p == "fabric":
        base = _rgb(h, 0.6, 0.6)
        weave = 0.9 + 0.1 * ((np.floor(xx * 64) + np.floor(yy * 64)) % 2)
        img = base * (weave * (0.85 + 0.15 * _smooth_noise(rng, 16)))[..., None]
    elif p == "picture":
        img = np.empty((TILE, TILE, 3), np.float32)
        img[:] = _rgb(h + 0.5, 0.2, 0.95)
        for _ in range(int(rng.integers(3, 7))):
            c = _rgb(rng.random(), 0.7 + 0.3 * rng.random(), 0.4 + 0.6 * rng.random())
            cx, cy, r = rng.random(), rng.random(), 0.1 + 0.25 * rng.random()
            if rng.random() < 0.5:
                mask = (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
            else:
                mask = (np.abs(xx - cx) < r) & (np.abs(yy - cy) < r * 0.6)
            img[mask] = c
        frame = (xx < 0.06) | (xx > 0.94) | (yy < 0.06) | (yy > 0.94)
        img[frame] = _rgb(0.1, 0.5, 0.3)
    else:  # ceiling
        img = np.full((TILE, TILE, 3), 0.93, np.float32) * (
            0.96 + 0.04 * _smooth_noise(rng, 8))[..., None]
    return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)


def build_atlas(materials: list[Material]) -> tuple[np.ndarray, np.ndarray]:
    """Pack the materials' tiles into one square atlas.

    Returns the atlas (S x S x 3 uint8) and, per material, its UV rectangle
    ``(u0, v0, u1, v1)`` inset by half a texel so nearest sampling never bleeds.
    """
    cols = 1
    while cols * cols < len(materials):
        cols *= 2
    size = cols * TILE
    atlas = np.zeros((size, size, 3), np.uint8)
    rects = np.zeros((len(materials), 4), np.float64)
    half = 0.5 / size
    for i, m in enumerate(materials):
        r, c = divmod(i, cols)
        atlas[r * TILE:(r + 1) * TILE, c * TILE:(c + 1) * TILE] = render_tile(m)
        # image row 0 is v = 1 in OpenGL convention: flip rows into v
        u0, u1 = c * TILE / size + half, (c + 1) * TILE / size - half
        v1, v0 = 1 - r * TILE / size - half, 1 - (r + 1) * TILE / size + half
        rects[i] = (u0, v0, u1, v1)
    return atlas, rects
