"""Band-limited procedural textures, evaluated at surface coordinates in metres.

Every pattern is box-filtered over the pixel's footprint on the surface (``fw``, metres, per
coordinate), so that the rendered image is nearly alias-free and bilinear warping is faithful:
stripes and rectangles use the exact box filter of a pulse train (difference of its running
integral); noise octaves finer than the footprint fade to their mean, as in mip-mapping.

Noise is read from periodic tiles of smooth value noise (bicubic upsampling of a random lattice,
baked once per seed) with ``cv2.remap``, which is ~10× faster than evaluating hashed lattice noise
per pixel in numpy; the tiles repeat every :data:`TILE_CELLS` cells.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

__all__ = ["NoiseTiles", "noise_tiles", "fbm", "blobs", "pulse", "pulses", "band", "TILE_CELLS"]

#: Lattice cells per noise tile period, and texels per cell of the baked tiles.
TILE_CELLS, TEXELS_PER_CELL = 256, 4
_NUM_TILES = 4
_MAP_COLUMNS = 1024  # cv2.remap wants 2-D maps with sides < 32767


class NoiseTiles:
    """Periodic tiles of smooth value noise in [0, 1] (mean 0.5), one per octave slot."""

    def __init__(self, seed: int):
        rng = np.random.default_rng([seed, 1009])
        pad = 4
        self.tiles = []
        for _ in range(_NUM_TILES):
            lattice = np.pad(rng.random((TILE_CELLS, TILE_CELLS), dtype=np.float32), pad, mode="wrap")
            up = cv2.resize(lattice, None, fx=TEXELS_PER_CELL, fy=TEXELS_PER_CELL,
                            interpolation=cv2.INTER_CUBIC)
            crop = pad * TEXELS_PER_CELL
            self.tiles.append(np.ascontiguousarray(up[crop:crop + TILE_CELLS * TEXELS_PER_CELL,
                                                      crop:crop + TILE_CELLS * TEXELS_PER_CELL]))

    def sample(self, slot: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Noise of tile ``slot`` at lattice coordinates x, y (1-D float arrays, any range), float32."""
        n = x.size
        rows = -(-n // _MAP_COLUMNS)
        maps = np.zeros((2, rows * _MAP_COLUMNS), np.float32)
        for m, c in enumerate((x, y)):
            # Wrap into the tile here: out-of-range coordinates put cv2.remap's BORDER_WRAP on a
            # path several times slower.
            maps[m, :n] = (c - np.floor(c * (1.0 / TILE_CELLS)) * TILE_CELLS) * TEXELS_PER_CELL
        out = cv2.remap(self.tiles[slot % _NUM_TILES], maps[0].reshape(rows, -1), maps[1].reshape(rows, -1),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        return out.ravel()[:n]

    def lattice(self, slot: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """A random value in [0, 1] per unit lattice cell ``(floor(x), floor(y))`` (piecewise
        constant)."""
        size = TILE_CELLS * TEXELS_PER_CELL
        ix = (np.floor(x).astype(np.int64) * TEXELS_PER_CELL) % size
        iy = (np.floor(y).astype(np.int64) * TEXELS_PER_CELL) % size
        return self.tiles[slot % _NUM_TILES][iy, ix]


@lru_cache(maxsize=4)
def noise_tiles(seed: int) -> NoiseTiles:
    return NoiseTiles(seed)


def _fade(fw, cell, fw_y=None, aspect=1.0):
    """Octave weight: 1 while the footprint is under 0.3 cell, 0 from one cell on (per axis)."""
    ratio = fw / cell if fw_y is None else np.maximum(fw / cell, fw_y / (aspect * cell))
    return np.clip((1.0 - ratio) * (1.0 / 0.7), 0.0, 1.0)


def fbm(x, y, fw, cells, amplitudes, tiles: NoiseTiles, slot: int = 0, fw_y=None, aspect: float = 1.0):
    """Zero-mean sum of noise octaves with cell sizes ``cells`` (m) at surface coordinates x, y
    (m, 1-D); an octave fades out as the footprint ``fw`` (m) grows from 0.3 to 1 cell, so nothing
    finer than a pixel is rendered. With ``fw_y`` the footprint is per axis and the cells are
    ``aspect`` times longer along y (streaks). Octave k reads tile ``slot + k``."""
    out = np.zeros_like(x)
    for k, (cell, amp) in enumerate(zip(cells, amplitudes)):
        weight = _fade(fw, cell, fw_y, aspect)
        if not weight.any():
            continue
        # Irrational shift per octave so that octaves sharing a tile do not line up.
        shift = 0.6180339887 * TILE_CELLS * (slot + k)
        out += amp * weight * (tiles.sample(slot + k, x / cell + shift, y / (aspect * cell) - shift) - 0.5)
    return out


def blobs(x, y, fw, cell: float, threshold: float, tiles: NoiseTiles, slot: int, fw_y=None,
          aspect: float = 1.0) -> np.ndarray:
    """Coverage in [0, 1] of patches where noise of cell size ``cell`` (m; ``aspect`` times longer
    along y) exceeds ``threshold``; their edges ramp over at least the footprint ``fw`` (m), and
    patches smaller than the footprint fade to the mean coverage ``1 - threshold``."""
    n = tiles.sample(slot, x / cell + 0.37 * TILE_CELLS, y / (aspect * cell) + 0.11 * TILE_CELLS)
    fw_max = fw if fw_y is None else np.maximum(fw, fw_y / aspect)
    steep = np.minimum(cell / (1.5 * np.maximum(fw_max, 1e-6)), 12.0)
    cover = np.clip(0.5 + (n - threshold) * steep, 0.0, 1.0)
    mean = 1.0 - threshold
    return mean + _fade(fw, cell, fw_y, aspect) * (cover - mean)


def pulse(x, period: float, lo: float, hi: float, fw) -> np.ndarray:
    """Box-filtered indicator of the pulse train ``[lo, hi] + k·period`` (0 <= lo < hi <= period):
    the fraction of ``[x - fw/2, x + fw/2]`` covered by pulses."""
    fw = np.maximum(fw, 1e-6)

    def covered(y):  # running integral of the pulse train from 0 to y
        k = np.floor(y / period)
        return k * (hi - lo) + np.clip(y - k * period, lo, hi) - lo

    return (covered(x + 0.5 * fw) - covered(x - 0.5 * fw)) / fw


def pulses(x, period: float, intervals, fw) -> list[np.ndarray]:
    """:func:`pulse` for several intervals ``(lo, hi)`` of one period, sharing the work."""
    fw = np.maximum(fw, 1e-6)
    ends = []
    for y in (x + 0.5 * fw, x - 0.5 * fw):
        k = np.floor(y * (1.0 / period))
        ends.append((k, y - k * period))
    (k1, r1), (k0, r0) = ends
    dk = k1 - k0
    inv_fw = 1.0 / fw
    return [(dk * (hi - lo) + np.clip(r1, lo, hi) - np.clip(r0, lo, hi)) * inv_fw for lo, hi in intervals]


def band(x, lo: float, hi: float, fw) -> np.ndarray:
    """Box-filtered indicator of the single interval ``[lo, hi]``."""
    fw = np.maximum(fw, 1e-6)
    return (np.clip(x + 0.5 * fw, lo, hi) - np.clip(x - 0.5 * fw, lo, hi)) / fw
