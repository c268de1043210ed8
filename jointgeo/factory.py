"""Config-driven construction of the networks (one section per network, ARFlow-style factories).

A model config is a mapping with optional sections ``depth``, ``pose`` and ``flow`` whose keys are the
fields of :class:`~jointgeo.nets.DepthNetConfig`, :class:`~jointgeo.nets.PoseNetConfig` and
:class:`~jointgeo.nets.FlowNetConfig`; missing keys take the dataclass defaults, which mirror
``configs/model/default.yaml``. Files are read and sections built by the one loader
(:func:`vo_core.presets.read_yaml`, :func:`~vo_core.presets.build_config`): unknown keys and values of
the wrong type are errors (a typo must not silently fall back).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from vo_core.errors import InputError
from vo_core.configs import config_path
from vo_core.presets import build_config, read_yaml

from .nets import DepthNet, DepthNetConfig, FlowNet, FlowNetConfig, PoseNet, PoseNetConfig

__all__ = ["MODEL_CONFIG_DIR", "load_model_config", "config_from_dict", "build_depth_net",
           "build_pose_net", "build_flow_net", "build_networks"]

#: ``configs/model`` of the checkout (named presets: ``default``, ``lite``).
MODEL_CONFIG_DIR = config_path("model")

_SECTIONS = {"depth": DepthNetConfig, "pose": PoseNetConfig, "flow": FlowNetConfig}


def load_model_config(name_or_path: str | Path) -> dict:
    """A preset name (``"default"``, ``"lite"``) or a YAML path → the config mapping."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = MODEL_CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        presets = sorted(p.stem for p in MODEL_CONFIG_DIR.glob("*.yaml"))
        raise InputError(f"model config {str(name_or_path)!r} not found",
                         f"pass a YAML file or one of the presets {presets}")
    cfg = read_yaml(path, "model config")
    if set(cfg) - set(_SECTIONS):
        raise InputError(f"model config {path} must have only the sections {sorted(_SECTIONS)}",
                         "remove or rename the other top-level keys")
    return cfg


def config_from_dict(cls, section: Mapping[str, Any] | None, name: str = ""):
    """Dataclass ``cls`` from section ``name`` of a model config (:func:`vo_core.presets.build_config`:
    unknown keys and wrong types raise :class:`InputError`)."""
    return build_config(cls, dict(section or {}), where=name)


def build_depth_net(cfg: Mapping[str, Any] | None = None) -> DepthNet:
    """DepthNet from a ``depth`` section."""
    return DepthNet(config_from_dict(DepthNetConfig, cfg, "depth"))


def build_pose_net(cfg: Mapping[str, Any] | None = None) -> PoseNet:
    """PoseNet from a ``pose`` section."""
    return PoseNet(config_from_dict(PoseNetConfig, cfg, "pose"))


def build_flow_net(cfg: Mapping[str, Any] | None = None) -> FlowNet:
    """FlowNet from a ``flow`` section."""
    return FlowNet(config_from_dict(FlowNetConfig, cfg, "flow"))


def build_networks(cfg: Mapping[str, Any] | str | Path | None = None) -> dict:
    """``{"depth": DepthNet, "pose": PoseNet, "flow": FlowNet}`` from a whole model config (mapping,
    preset name or YAML path; None = defaults)."""
    if isinstance(cfg, (str, Path)):
        cfg = load_model_config(cfg)
    cfg = cfg or {}
    return {"depth": build_depth_net(cfg.get("depth")), "pose": build_pose_net(cfg.get("pose")),
            "flow": build_flow_net(cfg.get("flow"))}
