"""Surface appearance: albedo of the ground and of every material, times a constant Lambertian shade.

Each surface point's colour depends only on where it is on its surface (never on the viewer),
except for the anti-aliasing footprint (see :mod:`.texture`), so brightness constancy holds up to
that band-limiting. Colours are linear RGB in [0, 1]; shading runs in float32 (texture values need
no more, and it is the renderer's hot loop), geometry stays float64.
"""

from __future__ import annotations

import numpy as np

from .config import SyntheticConfig
from .raycast import GROUND, SKY, Geometry, View
from .road import Road, yaw_rotation
from .scene import BUILDING, CAR_BODY, CAR_CABIN, HEDGE, MATERIALS, POLE, Scene
from .texture import NoiseTiles, band, blobs, fbm, noise_tiles, pulse, pulses

__all__ = ["shade_image", "shade_samples", "sun_direction", "face_shades"]

_F = np.float32
_AMBIENT = 0.45
_WHITE_PAINT = np.array([0.86, 0.86, 0.82], _F)
_GLASS = np.array([0.10, 0.13, 0.17], _F)
_LIT_GLASS = np.array([0.45, 0.43, 0.34], _F)
_WINDOW_FRAME = np.array([0.80, 0.80, 0.76], _F)
_HEADLIGHT = np.array([0.95, 0.9, 0.7], _F)
_ASPHALT_TINT = np.array([1.0, 1.0, 1.03], _F)
_CONCRETE_TINT = np.array([1.0, 0.98, 0.95], _F)
_SOIL_TINT = np.array([0.42, 0.48, 0.30], _F)
# Sky colour at the horizon and at the zenith.
_HORIZON, _ZENITH = np.array([0.86, 0.88, 0.90], _F), np.array([0.42, 0.60, 0.88], _F)
# Building facades: window cells (m) and bricks (m).
_CELL_A, _CELL_B = 2.6, 3.2
_BRICK_A, _BRICK_B = 0.6, 0.3


def sun_direction(config: SyntheticConfig) -> np.ndarray:
    """Unit vector towards the sun in the scene frame (y down)."""
    az, el = np.radians(config.sun_azimuth_deg), np.radians(config.sun_elevation_deg)
    return np.array([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)])


def face_shades(scene: Scene, sun: np.ndarray) -> np.ndarray:
    """N×6 Lambertian factor of every box face (face = 2·axis + (0 for +half, 1 for -half))."""
    out = np.empty((len(scene), 6))
    for f in range(6):
        n_local = np.zeros(3)
        n_local[f // 2] = 1.0 if f % 2 == 0 else -1.0
        normals = np.array([yaw_rotation(y) @ n_local for y in scene.shade_yaw]).reshape(-1, 3)
        out[:, f] = _AMBIENT + (1.0 - _AMBIENT) * np.clip(normals @ sun, 0.0, None)
    return out


def shade_image(geometry: Geometry, view: View, rays: np.ndarray, scene: Scene, centre: np.ndarray,
                yaw: np.ndarray, shades: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """H×W×3 float32 linear RGB of a cast view; ``rays`` 3×H×W are its scene-frame pixel rays and
    ``centre``/``yaw`` the boxes' poses at this frame."""
    H, W = geometry.depth.shape
    rgb = shade_samples(geometry.depth.ravel(), geometry.box.ravel(), geometry.face.ravel(), rays.reshape(3, -1),
                        view, scene, centre, yaw, shades, sun)
    return rgb.reshape(H, W, 3)


def shade_samples(depth: np.ndarray, hit_box: np.ndarray, hit_face: np.ndarray, rays: np.ndarray, view: View,
                  scene: Scene, centre: np.ndarray, yaw: np.ndarray, shades: np.ndarray,
                  sun: np.ndarray) -> np.ndarray:
    """M×3 float32 linear RGB of M ray hits of ``view`` (``depth``, ``hit_box``, ``hit_face`` as in
    :class:`~.raycast.Geometry`, flat; ``rays`` 3×M scene frame, camera-z component 1); textures
    are filtered over ``view``'s pixel footprint."""
    tiles = noise_tiles(scene.config.seed)
    rgb = np.empty((len(depth), 3), _F)
    # Pixel steps of the ray, for the footprint: the ray through (u+1, v) is d + d_u. Footprints
    # are scaled by the filter width (SyntheticConfig.texture_filter_px) once, here.
    K_inv = np.linalg.inv(view.K)
    filter_px = scene.config.texture_filter_px
    d_u, d_v = view.R @ K_inv[:, 0] * filter_px, view.R @ K_inv[:, 1] * filter_px

    sky = np.flatnonzero(hit_box == SKY)
    if sky.size:
        d = rays[:, sky].astype(_F)
        elevation = np.clip(-d[1] / np.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2), 0.0, 1.0)
        rgb[sky] = _HORIZON + np.sqrt(elevation)[:, None] * (_ZENITH - _HORIZON)

    ground = np.flatnonzero(hit_box == GROUND)
    if ground.size:
        albedo = _ground_albedo(scene.road, scene.config, tiles, depth[ground], rays[:, ground], view.C, d_u, d_v)
        rgb[ground] = albedo * _F(_AMBIENT + (1.0 - _AMBIENT) * max(-sun[1], 0.0))

    on_box = np.flatnonzero(hit_box >= 0)
    if on_box.size:
        # Grouped by material, so that each material's pixels are one contiguous slice.
        material = scene.material[hit_box[on_box]]
        on_box = np.concatenate([on_box[material == m] for m in MATERIALS])
        planes = _face_planes(scene, centre, yaw, shades, view.C, d_u, d_v)
        plane = hit_box[on_box] * 6 + hit_face[on_box]
        rgb[on_box] = _box_colours(scene, planes, plane, depth[on_box].astype(_F), rays[:, on_box].astype(_F),
                                   tiles)
    return rgb


# --- ground --------------------------------------------------------------------------------------
def _ground_albedo(road: Road, config: SyntheticConfig, tiles: NoiseTiles, t, d, C, d_u, d_v) -> np.ndarray:
    """M×3 albedo of the ground hits at depth t along rays d (3×M); d_u, d_v are the rays' steps
    over one filter width."""
    x, z = C[0] + t * d[0], C[2] + t * d[2]
    u, c, s = road.road_coordinates(x, z)
    u, v = u.astype(_F), road.s_at(z).astype(_F)
    # Footprint: derivative of the hit point on the plane y = 0 w.r.t. the pixel coordinates,
    # t·(step − d·step_y/d_y), projected across and along the road.
    d_lat, d_along = c * d[0] - s * d[2], s * d[0] + c * d[2]
    fw_u, fw_v = np.zeros_like(t), np.zeros_like(t)
    for step in (d_u, d_v):
        ratio = step[1] / d[1]
        fw_u += np.abs(c * step[0] - s * step[2] - d_lat * ratio)
        fw_v += np.abs(s * step[0] + c * step[2] - d_along * ratio)
    fw_u = (fw_u * t).astype(_F)
    fw_v = (fw_v * t).astype(_F)

    lw, curb = config.lane_width, config.lane_width + config.shoulder_width
    walk = curb + config.sidewalk_width
    fw = np.maximum(fw_u, fw_v)
    on_road = band(u, -curb, curb, fw_u)
    on_walk = band(u, curb, walk, fw_u) + band(u, -walk, -curb, fw_u)
    on_soil = np.clip(1.0 - on_road - on_walk, 0.0, 1.0)
    out = np.zeros((len(u), 3), _F)
    # Each surface is evaluated only where it covers part of the footprint.
    sel = np.flatnonzero(on_road > 0)
    if sel.size:
        us, vs, fu, fv = u[sel], v[sel], fw_u[sel], fw_v[sel]
        # Grain streaked along the road (cells 3x longer along it, where the footprint is longest),
        # lighter worn spots and darker repair patches with sharp but filtered edges.
        asphalt = 0.30 + fbm(us, vs, fu, (2.0, 0.6, 0.2, 0.07), (0.10, 0.10, 0.10, 0.09), tiles, 0, fv, 3.0)
        asphalt += (0.10 * blobs(us, vs, fu, 0.8, 0.66, tiles, 1, fv, 3.0)
                    - 0.10 * blobs(us, vs, fu, 1.5, 0.72, tiles, 2, fv, 2.0))
        centre_line = band(us, -0.08, 0.08, fu) * pulse(vs, 9.0, 0.0, 3.0, fv)  # 3 m dashes every 9 m
        edge_lines = band(us, lw - 0.12, lw + 0.03, fu) + band(us, -lw - 0.03, -lw + 0.12, fu)
        zebra = band(us, -lw, lw, fu) * pulse(vs, 73.0, 20.0, 24.0, fv) * pulse(us, 1.0, 0.0, 0.5, fu)
        marking = centre_line + edge_lines + zebra
        marking = np.clip(marking, 0.0, 1.0)[:, None]
        surface = (asphalt[:, None] * _ASPHALT_TINT) * (1.0 - marking) + marking * _WHITE_PAINT
        out[sel] += on_road[sel, None] * surface
    sel = np.flatnonzero(on_walk > 0)
    if sel.size:
        us, vs, fu, fv = u[sel], v[sel], fw_u[sel], fw_v[sel]
        joints = np.maximum(pulse(us, 0.75, 0.0, 0.05, fu), pulse(vs, 0.75, 0.0, 0.05, fv))
        concrete = (0.60 * (1.0 - 0.35 * joints)
                    + fbm(us, vs, fw[sel], (1.5, 0.4, 0.12), (0.08, 0.06, 0.05), tiles, 1))
        curbstone = (band(us, curb, curb + 0.3, fu) + band(us, -curb - 0.3, -curb, fu))[:, None]
        surface = (concrete[:, None] * _CONCRETE_TINT) * (1.0 - 0.4 * curbstone) + 0.3 * curbstone
        out[sel] += on_walk[sel, None] * surface
    sel = np.flatnonzero(on_soil > 0)
    if sel.size:
        us, vs, fws = u[sel], v[sel], fw[sel]
        soil = (0.55 + fbm(us, vs, fws, (5.0, 1.3, 0.4, 0.13), (0.35, 0.25, 0.2, 0.15), tiles, 2)
                + 0.3 * blobs(us, vs, fws, 0.7, 0.6, tiles, 3))
        out[sel] += on_soil[sel, None] * (soil[:, None] * _SOIL_TINT)
    return out


# --- boxes ---------------------------------------------------------------------------------------
# Columns of the per-face plane table (one row per box face, row = 6·box + face).
(_A0, _EA_X, _EA_Y, _EA_Z, _B0, _EB_X, _EB_Y, _EB_Z, _N_X, _N_Y, _N_Z, _EA_DU, _EA_DV, _EB_DU, _EB_DV, _N_DU,
 _N_DV, _WIDTH, _HEIGHT, _SHADE, _SIDE_X, _TOP) = range(22)


def _face_planes(scene: Scene, centre, yaw, shades, C, d_u, d_v) -> np.ndarray:
    """(6N)×22 float64 table of each box face at this frame: face coordinates ``a = A0 + e_a·(X−C)``
    and ``b = B0 + e_b·(X−C)`` of a scene point X (metres from the face's corner: sides use
    horizontal and height above the box's bottom, the top uses local x and z), the normal n, the
    pixel-step products needed for the footprint, the face size and its shade."""
    N = len(scene)
    c, s = np.cos(yaw), np.sin(yaw)
    ex = np.stack([c, np.zeros(N), -s], 1)  # local x axis in the scene
    ez = np.stack([s, np.zeros(N), c], 1)  # local z axis
    ey = np.tile([0.0, 1.0, 0.0], (N, 1))
    down = -ey  # b on side faces grows upwards
    half = scene.half
    rel = C[None, :] - centre  # camera relative to box centre
    out = np.zeros((N, 6, 22))
    for f in range(6):
        axis = f // 2
        if axis == 0:
            ea, eb, n, half_a, b0 = ez, down, ex, half[:, 2], half[:, 1] + (down * rel).sum(1)
        elif axis == 2:
            ea, eb, n, half_a, b0 = ex, down, ez, half[:, 0], half[:, 1] + (down * rel).sum(1)
        else:
            ea, eb, n, half_a, b0 = ex, ez, ey, half[:, 0], half[:, 2] + (ez * rel).sum(1)
        row = out[:, f]
        row[:, _A0] = half_a + (ea * rel).sum(1)
        row[:, _EA_X:_EA_Z + 1], row[:, _B0], row[:, _EB_X:_EB_Z + 1], row[:, _N_X:_N_Z + 1] = ea, b0, eb, n
        row[:, _EA_DU], row[:, _EA_DV] = ea @ d_u, ea @ d_v
        row[:, _EB_DU], row[:, _EB_DV] = eb @ d_u, eb @ d_v
        row[:, _N_DU], row[:, _N_DV] = n @ d_u, n @ d_v
        row[:, _WIDTH] = 2.0 * half_a
        row[:, _HEIGHT] = 2.0 * (half[:, 2] if axis == 1 else half[:, 1])
        row[:, _SHADE] = shades[:, f]
        row[:, _SIDE_X], row[:, _TOP] = axis == 0, axis == 1
    return out.reshape(N * 6, 22)


def _box_colours(scene: Scene, planes: np.ndarray, plane: np.ndarray, t, d, tiles) -> np.ndarray:
    """M×3 shaded colour of box hits: plane row per pixel, depth t (M,), rays d (3×M), float32;
    the pixels are sorted by material."""
    P = np.ascontiguousarray(planes.T, dtype=_F).take(plane, axis=1)  # 22×M, rows contiguous

    def dot(e0, v):
        return P[e0] * v[0] + P[e0 + 1] * v[1] + P[e0 + 2] * v[2]

    ea_d, eb_d = dot(_EA_X, d), dot(_EB_X, d)
    a = P[_A0] + t * ea_d
    b = P[_B0] + t * eb_d
    # Footprint: derivative of the hit point on the face plane w.r.t. the pixel coordinates,
    # t·(step − d·(n·step)/(n·d)), projected on the two face directions.
    inv_nd = 1.0 / dot(_N_X, d)
    ru, rv = P[_N_DU] * inv_nd, P[_N_DV] * inv_nd
    fw_a = t * (np.abs(P[_EA_DU] - ea_d * ru) + np.abs(P[_EA_DV] - ea_d * rv))
    fw_b = t * (np.abs(P[_EB_DU] - eb_d * ru) + np.abs(P[_EB_DV] - eb_d * rv))

    box = plane // 6
    material = scene.material[box]
    albedo = scene.albedo.astype(_F)[box]
    offset = scene.texture_offset.astype(_F)[box]
    width, height = P[_WIDTH], P[_HEIGHT]
    side_x, top = P[_SIDE_X] > 0, P[_TOP] > 0
    out = np.empty((len(t), 3), _F)
    for kind, fn in ((BUILDING, _building), (POLE, _pole), (CAR_BODY, _car_body), (CAR_CABIN, _cabin),
                     (HEDGE, _hedge)):
        lo, hi = np.searchsorted(material, kind, "left"), np.searchsorted(material, kind, "right")
        if hi > lo:
            k = slice(lo, hi)
            out[k] = fn(a[k], b[k], fw_a[k], fw_b[k], top[k], side_x[k], width[k], height[k], albedo[k],
                        offset[k], tiles)
    return out * P[_SHADE][:, None]


def _noise(a, b, fw_a, fw_b, offset, cells, amps, tiles, slot):
    return fbm(a + offset[:, 0], b + offset[:, 1], np.maximum(fw_a, fw_b), cells, amps, tiles, slot)


def _building(a, b, fw_a, fw_b, top, side_x, width, height, albedo, offset, tiles):
    wall = 1.0 + _noise(a, b, fw_a, fw_b, offset, (2.5, 0.6, 0.15), (0.30, 0.22, 0.15), tiles, 0)
    # Running-bond bricks: every other course is shifted by half a brick.
    course = np.floor(b * (1.0 / _BRICK_B))
    mortar = np.maximum(pulse(b, _BRICK_B, 0.0, 0.03, fw_b),
                        pulse(a + 0.5 * _BRICK_A * (course % 2), _BRICK_A, 0.0, 0.03, fw_a))
    # Per window cell: the window's frame (outer) and its two panes split by a mullion, along a
    # and b; along b also a slab band at every floor.
    a_outer, a_pane1, a_pane2 = pulses(a, _CELL_A, ((0.7, 1.9), (0.78, 1.27), (1.33, 1.82)), fw_a)
    b_outer, b_pane1, b_pane2, slab = pulses(b, _CELL_B, ((1.0, 2.5), (1.08, 1.85), (1.91, 2.42), (0.0, 0.22)),
                                             fw_b)
    # A darker plinth and the floor slabs.
    bands = np.clip(band(b, 0.0, 0.8, fw_b) + slab, 0.0, 1.0)
    rgb = albedo * (wall * (1.0 - 0.25 * mortar) * (1.0 - 0.3 * bands))[:, None]
    # Windows: a light frame around four panes, inside the facade's margins.
    on_facade = (band(b, 0.9, np.maximum(height - 0.6, 0.9), fw_b)
                 * band(a, 0.5, np.maximum(width - 0.5, 0.5), fw_a))
    outer = a_outer * b_outer * on_facade
    glass_cover = (a_pane1 + a_pane2) * (b_pane1 + b_pane2) * on_facade
    # Some windows are lit or reflect the sky: a per-window value, faded to its mean once the
    # footprint spans windows (else it would alias).
    lit = tiles.lattice(3, np.floor(a * (1.0 / _CELL_A)) + np.floor(offset[:, 0]), b * (1.0 / _CELL_B))
    lit = 0.5 + (lit - 0.5) * np.clip((1.3 - fw_a) * (1.0 / 0.8), 0.0, 1.0)
    glass = _GLASS + lit[:, None] * _LIT_GLASS
    rgb += outer[:, None] * (_WINDOW_FRAME - rgb)
    rgb += glass_cover[:, None] * (glass - rgb)
    if top.any():
        rgb[top] = (0.33 + _noise(a[top], b[top], fw_a[top], fw_b[top], offset[top], (1.2, 0.3), (0.12, 0.1),
                                  tiles, 1))[:, None]
    return rgb


def _pole(a, b, fw_a, fw_b, top, side_x, width, height, albedo, offset, tiles):
    rgb = albedo * (1.0 + _noise(a, b, fw_a, fw_b, offset, (0.8, 0.2), (0.2, 0.15), tiles, 2))[:, None]
    white = band(b, 1.0, 1.4, fw_b)[:, None]
    dark = band(b, 2.6, 2.8, fw_b)[:, None]
    rgb = rgb * (1.0 - white - dark) + white * _WHITE_PAINT + dark * 0.08
    return np.where(top[:, None], albedo, rgb)


def _car_body(a, b, fw_a, fw_b, top, side_x, width, height, albedo, offset, tiles):
    rgb = albedo * (1.0 + _noise(a, b, fw_a, fw_b, offset, (0.7, 0.2), (0.15, 0.1), tiles, 3))[:, None]
    trim = band(b, 0.0, 0.3, fw_b)
    low = band(b, 0.0, 0.65, fw_b)
    wheels = (band(a, 0.55, 1.25, fw_a) + band(a, width - 1.25, width - 0.55, fw_a)) * low
    lights = (band(a, 0.12, 0.45, fw_a) + band(a, width - 0.45, width - 0.12, fw_a)) * band(b, 0.62, 0.82, fw_b)
    dark = np.clip(trim + np.where(side_x, wheels, 0.0), 0.0, 1.0)[:, None]
    lights = np.where(side_x | top, 0.0, lights)[:, None]
    rgb = rgb * (1.0 - dark - lights) + dark * 0.06 + lights * _HEADLIGHT
    return np.where(top[:, None], albedo, rgb)


def _cabin(a, b, fw_a, fw_b, top, side_x, width, height, albedo, offset, tiles):
    side_pillars = (band(a, 0.0, 0.12, fw_a) + band(a, 0.5 * width - 0.06, 0.5 * width + 0.06, fw_a)
                    + band(a, width - 0.12, width, fw_a))
    end_pillars = band(a, 0.0, 0.1, fw_a) + band(a, width - 0.1, width, fw_a)
    pillars = np.where(side_x, side_pillars, end_pillars)
    frame = np.clip(pillars + band(b, height - 0.08, height, fw_b), 0.0, 1.0)[:, None]
    rgb = frame * albedo + (1.0 - frame) * _GLASS
    return np.where(top[:, None], albedo, rgb)


def _hedge(a, b, fw_a, fw_b, top, side_x, width, height, albedo, offset, tiles):
    # Leaves: dark gaps and bright clusters at two scales, the richest corner texture of the scene.
    x, y, fw = a + offset[:, 0], b + offset[:, 1], np.maximum(fw_a, fw_b)
    leaves = (0.75 + fbm(x, y, fw, (0.5, 0.15), (0.3, 0.25), tiles, 0)
              + 0.5 * blobs(x, y, fw, 0.22, 0.62, tiles, 1) - 0.35 * blobs(y, x, fw, 0.12, 0.7, tiles, 2))
    return albedo * np.clip(leaves, 0.05, 2.0)[:, None]
