"""COLMAP (pycolmap 4.2.1) as monovo's offline structure-from-motion reference (``--frontend colmap``).

Pipeline of :meth:`ColmapFrontEnd.run`: write the frames into a work folder, SIFT extraction on
the CPU with the known intrinsics as one shared camera (``PINHOLE``, held fixed; a camera guessed
from ``--fov`` is a ``SIMPLE_PINHOLE`` whose focal length bundle adjustment refines), sequential matching with an overlap window (loop
detection off by default), incremental mapping (``pycolmap.incremental_mapping``; ``mapper: global``
runs ``pycolmap.global_mapping``). The largest model becomes the trajectory, in monovo's convention
(:mod:`vo_core.pose`): ``T_world_cam = inv(cam_from_world)``, re-based so that the first registered
frame is the identity; its scale is COLMAP's arbitrary one. Frames COLMAP did not register get no
step (they are ``RunResult.missing_frames``); the other models are reported in ``RunResult.notes``.

Work folder: ``<work_dir>/<content hash>/`` with ``images/``, ``database.db`` and ``sparse/<k>/``.
The hash covers the frames' pixels and indices, the camera and the options, so running the same
frames again reuses the finished reconstruction; ``clean=True`` removes the folder afterwards.
"""

from __future__ import annotations

# cv2 before pycolmap: with pycolmap's bundled libraries loaded first, cv2's PNG codec crashes the
# process ("double free or corruption", opencv-python-headless 5.1 + pycolmap 4.2.1 wheels).
import cv2  # noqa: I001

import contextlib
import hashlib
import json
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from vo_core.camera import Camera
from vo_core.configs import config_path
from vo_core.errors import InputError
from vo_core.frame import Frame
from vo_core.frontend import FrontEnd, ProgressFn, RunResult, StepResult
from vo_core.pose import invert
from vo_core.presets import at_least, in_range, load_preset_config, one_of

__all__ = ["ColmapConfig", "load_colmap_config", "ColmapFrontEnd", "DEFAULT_COLMAP_YAML", "MAPPERS",
           "colmap_camera", "trajectory_from_reconstruction"]

DEFAULT_COLMAP_YAML = config_path("run", "colmap.yaml")
MAPPERS = ("incremental", "global")
#: Bump when the work-folder layout or the pipeline changes, so old caches are not reused.
_CACHE_VERSION = 1


# ------------------------------------------------------------------------------------------------
# Configuration (mirrored by configs/run/colmap.yaml)
# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ColmapConfig:
    """COLMAP parameters (see ``configs/run/colmap.yaml`` for the why of each default)."""

    max_num_features: int = 4096
    #: SIFT's first octave: -1 (COLMAP's default) doubles the image first (4× the pixels, finds
    #: smaller features); 0 works at the image's own resolution.
    first_octave: int = 0
    #: COLMAP downsizes larger images to this longest side for extraction (-1: never).
    max_image_size: int = -1
    #: Sequential matching: each frame against the next ``overlap`` frames.
    overlap: int = 10
    quadratic_overlap: bool = False
    loop_detection: bool = False
    mapper: str = "incremental"
    #: Verified matches a pair needs to be used by the mapper.
    min_num_matches: int = 15
    #: Initial pair: largest share of forward motion in its baseline. COLMAP's 0.95 suits photo
    #: collections; a forward-driving camera has no pair below it (KITTI 00 at full size: no model).
    init_max_forward_motion: float = 1.0
    #: Initial pair: minimum triangulation angle (deg); COLMAP's 16 is rare between nearby frames
    #: of a forward-driving camera, so the mapper spends its time relaxing it.
    init_min_tri_angle: float = 4.0
    #: Threads of every stage (-1: all cores).
    num_threads: int = -1
    seed: int = 0
    #: Self-calibration of the focal length in bundle adjustment: ``guessed`` (only a camera guessed from
    #: --fov), ``always`` (COLMAP's own default; one focal length when fx = fy) or ``never``.
    refine_focal_length: str = "guessed"

    def __post_init__(self):
        one_of(self, "mapper", choices=MAPPERS, what="COLMAP mapper")
        one_of(self, "refine_focal_length", choices=("guessed", "always", "never"))
        at_least(self, 64, "max_num_features")
        at_least(self, 1, "overlap")
        at_least(self, 5, "min_num_matches")
        one_of(self, "first_octave", choices=(-1, 0, 1))
        in_range(self, 0.0, 90.0, "init_min_tri_angle", bounds="()")
        in_range(self, 0.0, 1.0, "init_max_forward_motion", bounds="(]")


def load_colmap_config(config: Any = None, **overrides) -> ColmapConfig:
    """Defaults, then a preset (YAML path with ``frontend: colmap`` / ``options:``, mapping or
    instance), then keyword overrides (:func:`vo_core.presets.load_preset_config`)."""
    return load_preset_config(ColmapConfig, config, kind_key="frontend", kind="colmap", flag="--config", **overrides)


# ------------------------------------------------------------------------------------------------
# Camera and trajectory conversions (pure)
# ------------------------------------------------------------------------------------------------
def refines_focal(camera: Camera, mode: str) -> bool:
    """Whether bundle adjustment refines ``camera``'s focal length (``ColmapConfig.refine_focal_length``)."""
    return mode == "always" or (mode == "guessed" and bool(camera.guessed))


def colmap_camera(camera: Camera, refine_focal: bool = False) -> tuple[str, list[float]]:
    """COLMAP camera model name and parameters for monovo intrinsics.

    COLMAP puts the image origin at the top-left *corner* (the first pixel's centre is (0.5, 0.5));
    monovo/OpenCV at that pixel's centre, hence the +0.5 on the principal point. A camera guessed
    from ``--fov`` becomes SIMPLE_PINHOLE (one focal length, what the guess assumes): with PINHOLE,
    bundle adjustment moved fx and fy apart (KITTI, --fov 70: fx 443→400 but fy 443→449); so does a
    calibrated camera with fx = fy whose focal length is refined (``refine_focal``).
    Distortion, when a source did not undistort, maps to OPENCV (k1, k2, p1, p2) or FULL_OPENCV.
    """
    fx, fy, cx, cy = camera.fx, camera.fy, camera.cx + 0.5, camera.cy + 0.5
    d = np.zeros(8)
    d[: min(len(camera.dist), 8)] = camera.dist[:8]
    if not np.any(d):
        if camera.guessed or (refine_focal and abs(fx - fy) <= 1e-9 * fx):
            return "SIMPLE_PINHOLE", [0.5 * (fx + fy), cx, cy]
        return "PINHOLE", [fx, fy, cx, cy]
    if not np.any(d[4:]):
        return "OPENCV", [fx, fy, cx, cy, *d[:4]]
    k1, k2, p1, p2, k3 = d[:5]
    return "FULL_OPENCV", [fx, fy, cx, cy, k1, k2, p1, p2, k3, *d[5:8]]


def trajectory_from_reconstruction(reconstruction, frame_of_name: Mapping[str, int]) -> tuple[list[int], np.ndarray]:
    """``(frame indices, N×4×4 T_world_cam)`` of the registered images, in frame order.

    ``T_world_cam = inv(cam_from_world)``, then re-based: the first registered frame is the identity.
    """
    posed = []
    for image_id in reconstruction.reg_image_ids():
        image = reconstruction.image(image_id)
        T_cam_world = np.eye(4)
        T_cam_world[:3, :4] = image.cam_from_world().matrix()
        posed.append((frame_of_name[image.name], invert(T_cam_world)))
    posed.sort(key=lambda item: item[0])
    indices = [i for i, _ in posed]
    poses = np.stack([T for _, T in posed])
    return indices, invert(poses[0])[None] @ poses


# ------------------------------------------------------------------------------------------------
# The front end
# ------------------------------------------------------------------------------------------------
@contextlib.contextmanager
def _quiet_glog(verbose: bool):
    """COLMAP logs every step through glog to stderr; keep errors only unless ``verbose``."""
    import pycolmap

    if verbose:
        yield
        return
    previous = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = 2  # glog levels: 0 INFO, 1 WARNING, 2 ERROR
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = previous


class ColmapFrontEnd(FrontEnd):
    """Offline SfM reference: :meth:`run` poses what COLMAP registers; :meth:`step` is not supported.

    Args:
        config: None (defaults), a :class:`ColmapConfig`, a mapping or a YAML path
            (``configs/run/colmap.yaml`` layout).
        work_dir: folder for images, database and models (vo-run: ``<out>/colmap_work``); None
            uses a temporary folder that is removed afterwards.
        clean: remove this run's work folder after the run (no reuse next time).
        verbose: let COLMAP's own logging through.
        **overrides: any field of :class:`ColmapConfig` (e.g. ``max_num_features=1024``).
    """

    name = "colmap"
    online = False
    cli_options = frozenset({"work_dir", "clean", "verbose"})

    def __init__(self, config: Any = None, work_dir: Path | str | None = None, clean: bool = False,
                 verbose: bool = False, **overrides):
        self.config = load_colmap_config(config, **overrides)
        self.work_dir = None if work_dir is None else Path(work_dir)
        self.clean = bool(clean) or work_dir is None
        self.verbose = bool(verbose)

    def reset(self) -> None:
        """Nothing to forget: every :meth:`run` starts from its frames."""

    def step(self, frame: Frame) -> StepResult:
        raise InputError("COLMAP is an offline method and cannot pose one frame at a time",
                         "call run(frames) on the whole sequence (vo-run does), or choose an online front end")

    # --------------------------------------------------------------------------------------------
    def run(self, frames: Iterable[Frame], progress: ProgressFn | None = None) -> RunResult:
        from tqdm import tqdm

        t0 = time.perf_counter()
        root = self.work_dir if self.work_dir is not None else Path(tempfile.mkdtemp(prefix="monovo-colmap-"))
        root.mkdir(parents=True, exist_ok=True)
        incoming = Path(tempfile.mkdtemp(prefix="incoming-", dir=root))
        work = incoming
        try:
            frame_index, timestamps, camera, digest = self._write_frames(frames, incoming / "images")
            if len(frame_index) < 2:
                raise InputError(f"COLMAP needs at least 2 frames, got {len(frame_index)}",
                                 "give a longer input (check --max-frames/--stride)")
            work = root / digest[:16]
            cached = (work / "done.json").is_file()
            if not cached:  # a folder without done.json is an interrupted run: start it again
                shutil.rmtree(work, ignore_errors=True)
                incoming.rename(work)
            name_to_frame = {_image_name(i): i for i in frame_index}
            if cached:
                print(f"colmap: reusing the reconstruction in {work} (same frames and options)", file=sys.stderr)
                models, stage_seconds = self._load_models(work)
            else:
                print(f"colmap: offline structure from motion on {len(frame_index)} frames "
                      f"(extraction, matching, mapping); poses appear when it is done", file=sys.stderr)
                models, stage_seconds = self._reconstruct(work, sorted(name_to_frame), camera, tqdm)
            result = self._result(models, name_to_frame, timestamps, frame_index, camera, stage_seconds,
                                  cached, work, t0)
        finally:
            shutil.rmtree(incoming, ignore_errors=True)
            if self.clean:
                shutil.rmtree(work, ignore_errors=True)
                with contextlib.suppress(OSError):
                    root.rmdir()  # only if nothing else is in it
        if progress is not None:
            for step in result.steps:
                progress(step)
        return result

    def _write_frames(self, frames: Iterable[Frame], image_dir: Path):
        """Write the frames as PNGs; returns indices, timestamps, the shared camera and the hash."""
        image_dir.mkdir(parents=True)
        sha = hashlib.sha256()
        sha.update(json.dumps({"version": _CACHE_VERSION, "config": asdict(self.config)}, sort_keys=True).encode())
        indices, timestamps, camera = [], {}, None
        for frame in frames:
            if camera is None:
                camera = frame.camera
                sha.update(json.dumps({"K": camera.K.tolist(), "dist": camera.dist.tolist(),
                                       "guessed": camera.guessed}).encode())
            elif (frame.camera.width, frame.camera.height) != camera.size or not np.allclose(frame.camera.K, camera.K):
                raise InputError(f"frame {frame.index} has other intrinsics than the first frame",
                                 "COLMAP runs here with one shared camera; give one camera's frames")
            if frame.index in timestamps:
                raise InputError(f"frame index {frame.index} appears twice", "give each frame once")
            image = np.ascontiguousarray(frame.image)
            sha.update(f"{frame.index}:{image.shape}".encode())
            sha.update(image.tobytes())
            if not cv2.imwrite(str(image_dir / _image_name(frame.index)), image):
                raise InputError(f"could not write frame {frame.index} into {image_dir}",
                                 "check that the output folder is writable and has space")
            indices.append(frame.index)
            timestamps[frame.index] = frame.timestamp
        return indices, timestamps, camera, sha.hexdigest()

    def _reconstruct(self, work: Path, names: list[str], camera: Camera, tqdm) -> tuple[list, dict]:
        import pycolmap

        cfg = self.config
        database, images, sparse = work / "database.db", work / "images", work / "sparse"
        sparse.mkdir(exist_ok=True)
        refine = refines_focal(camera, cfg.refine_focal_length)
        model, params = colmap_camera(camera, refine)
        seconds = {}
        bar = tqdm(total=len(names), desc="colmap extraction", unit="frame", file=sys.stderr,
                   dynamic_ncols=True)
        with _quiet_glog(self.verbose):
            pycolmap.set_random_seed(cfg.seed)
            t = time.perf_counter()
            reader = pycolmap.ImageReaderOptions()
            reader.camera_model = model
            reader.camera_params = ",".join(repr(float(p)) for p in params)
            extraction = pycolmap.FeatureExtractionOptions()
            extraction.num_threads = cfg.num_threads
            extraction.max_image_size = cfg.max_image_size
            extraction.sift.max_num_features = cfg.max_num_features
            extraction.sift.first_octave = cfg.first_octave
            pycolmap.extract_features(database, images, image_names=names, camera_mode=pycolmap.CameraMode.SINGLE,
                                      reader_options=reader, extraction_options=extraction,
                                      device=pycolmap.Device.cpu)
            seconds["extraction"] = time.perf_counter() - t
            bar.update(len(names))
            bar.close()

            t = time.perf_counter()
            bar = tqdm(total=1, desc="colmap matching", unit="stage", file=sys.stderr, dynamic_ncols=True)
            matching = pycolmap.FeatureMatchingOptions()
            matching.num_threads = cfg.num_threads
            pairing = pycolmap.SequentialPairingOptions()
            pairing.overlap = cfg.overlap
            pairing.quadratic_overlap = cfg.quadratic_overlap
            pairing.loop_detection = cfg.loop_detection
            pycolmap.match_sequential(database, matching_options=matching, pairing_options=pairing,
                                      device=pycolmap.Device.cpu)
            seconds["matching"] = time.perf_counter() - t
            bar.update(1)
            bar.close()

            t = time.perf_counter()
            bar = tqdm(total=len(names), desc="colmap mapping", unit="frame", file=sys.stderr,
                       dynamic_ncols=True)
            if cfg.mapper == "incremental":
                options = pycolmap.IncrementalPipelineOptions()
                options.num_threads = cfg.num_threads
                options.random_seed = cfg.seed
                options.min_num_matches = cfg.min_num_matches
                options.extract_colors = False
                options.ba_refine_focal_length = refine
                options.ba_refine_principal_point = False
                options.ba_refine_extra_params = False
                options.mapper.abs_pose_refine_focal_length = refine
                options.mapper.abs_pose_refine_extra_params = False
                options.mapper.init_min_tri_angle = cfg.init_min_tri_angle
                options.mapper.init_max_forward_motion = cfg.init_max_forward_motion
                reconstructions = pycolmap.incremental_mapping(database, images, sparse, options=options,
                                                               next_image_callback=lambda: bar.update(1))
            else:
                options = pycolmap.GlobalPipelineOptions()
                options.num_threads = cfg.num_threads
                options.random_seed = cfg.seed
                options.min_num_matches = cfg.min_num_matches
                options.mapper.bundle_adjustment.refine_focal_length = refine
                options.mapper.bundle_adjustment.refine_principal_point = False
                options.mapper.bundle_adjustment.refine_extra_params = False
                reconstructions = pycolmap.global_mapping(database, images, sparse, options=options)
            seconds["mapping"] = time.perf_counter() - t
            models = sorted(reconstructions.values(), key=lambda r: r.num_reg_images(), reverse=True)
            bar.n = models[0].num_reg_images() if models else 0  # the callback skips the initial pair
            bar.close()
        # global_mapping and the incremental pipeline both write sparse/<k>; rewrite in size order so
        # a cached run reads back the same "largest first" list.
        shutil.rmtree(sparse, ignore_errors=True)
        for k, rec in enumerate(models):
            (sparse / str(k)).mkdir(parents=True)
            rec.write(sparse / str(k))
        (work / "done.json").write_text(json.dumps({"models": len(models), "stage_seconds": seconds}))
        return models, seconds

    @staticmethod
    def _load_models(work: Path) -> tuple[list, dict]:
        import pycolmap

        done = json.loads((work / "done.json").read_text())
        models = [pycolmap.Reconstruction(work / "sparse" / str(k)) for k in range(done["models"])]
        return models, done["stage_seconds"]

    def _result(self, models, name_to_frame, timestamps, frame_index, camera, stage_seconds, cached,
                work, t0) -> RunResult:
        n = len(frame_index)
        if not models or models[0].num_reg_images() < 2:
            raise InputError(f"COLMAP registered none of the {n} frames (no two frames gave an initial model)",
                             "check that the frames overlap and show texture, use more frames or a lower "
                             "--stride, or lower init_min_tri_angle/min_num_matches in the --config YAML")
        indices, poses = trajectory_from_reconstruction(models[0], name_to_frame)
        largest = models[0]
        steps = [StepResult(i, timestamps[i], T, diagnostics={"registered_by": "colmap"})
                 for i, T in zip(indices, poses)]
        cam = largest.cameras[next(iter(largest.cameras))] if largest.num_cameras() else None
        refined = refines_focal(camera, self.config.refine_focal_length)
        others = []
        for rec in models[1:]:
            idx = sorted(name_to_frame[rec.image(i).name] for i in rec.reg_image_ids())
            others.append({"registered": len(idx), "first_frame": idx[0], "last_frame": idx[-1]})
        notes = {
            "colmap": {
                "mapper": self.config.mapper,
                "registered": len(indices),
                "frames": n,
                "models": len(models),
                "other_models": others,
                "points3D": int(largest.num_points3D()),
                "mean_reprojection_error_px": float(largest.compute_mean_reprojection_error()),
                "camera_model": colmap_camera(camera, refined)[0],
                "camera_params": [float(p) for p in cam.params] if cam is not None else None,
                "camera_refined": refined,
                "stage_seconds": stage_seconds,
                "cache": "reused" if cached else "computed",
                "work_dir": None if self.clean else str(work),
                "scale": "arbitrary (COLMAP's); compare after Sim(3) alignment",
            }
        }
        if others:
            notes["colmap"]["warning"] = (f"COLMAP split the frames into {len(models)} models; the largest "
                                          f"({len(indices)} frames) is the trajectory, the others are listed")
        return RunResult(self.name, steps, time.perf_counter() - t0, list(frame_index), notes)


def _image_name(index: int) -> str:
    """File name of a frame; zero-padded so that COLMAP's name order is the frame order."""
    return f"frame_{index:08d}.png"
