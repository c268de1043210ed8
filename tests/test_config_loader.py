"""The one config loader (vo_core.presets.build_config) and the checks of __post_init__."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pytest

from vo_core.configs import config_root
from vo_core.errors import InputError
from vo_core.presets import (above, at_least, build_config, in_range, non_negative, one_of, positive, read_yaml,
                             require)


@dataclass(frozen=True)
class Inner:
    gain: float = 1.0
    flag: bool = False


@dataclass(frozen=True)
class Pair:
    sequence_form = "[a, b]"  # a class attribute, not a field: the list form is opt-in

    a: float = 0.0
    b: float = 0.0


@dataclass(frozen=True)
class Outer:
    count: int = 3
    name: str = "x"
    limit: float | None = None
    where: Path | None = None
    mode: Literal["fast", "slow"] = "fast"
    size: tuple[int, int] = (4, 2)
    steps: tuple[float, ...] = (1.0,)
    extra: dict[str, Any] = field(default_factory=dict)
    inner: Inner = field(default_factory=Inner)
    items: tuple[Inner, ...] = ()
    pair: Pair = field(default_factory=Pair)


def _fails(values, *needles, file=None):
    with pytest.raises(InputError) as err:
        build_config(Outer, values, file=file)
    msg = str(err.value)
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, msg
    return msg


def test_a_mapping_becomes_the_typed_dataclass():
    cfg = build_config(Outer, {"count": np.int64(5), "limit": 2, "where": "a/b", "mode": "slow", "size": [8, 6],
                               "steps": [1, 2.5], "inner": {"gain": 3}, "items": [{"flag": True}, {}],
                               "pair": [1, 2], "extra": {"k": [1]}})
    assert cfg == Outer(count=5, limit=2.0, where=Path("a/b"), mode="slow", size=(8, 6), steps=(1.0, 2.5),
                        inner=Inner(gain=3.0), items=(Inner(flag=True), Inner()), pair=Pair(1.0, 2.0),
                        extra={"k": [1]})
    assert type(cfg.count) is int and type(cfg.limit) is float and type(cfg.inner.gain) is float
    assert build_config(Outer, {}) == Outer() and build_config(Outer, {"limit": None}).limit is None


def test_unknown_keys_are_rejected_naming_the_key_the_file_and_the_valid_keys():
    msg = _fails({"cuont": 3}, "unknown key 'cuont' for Outer", "valid keys: count, name,", file="run.yaml")
    assert msg.startswith("run.yaml: ")
    _fails({"inner": {"gian": 1}}, "unknown key 'gian' for Inner in inner", "valid keys: gain, flag")


def test_a_none_default_field_is_still_type_checked():
    _fails({"limit": "big"}, "limit = 'big'", "wrong type", "a number or null")
    _fails({"where": 3}, "where = 3", "a path or null")


@pytest.mark.parametrize("values, needles", [
    ({"count": True}, ("count = True", "an integer")),       # bool is not an int
    ({"count": 2.0}, ("count = 2.0", "an integer")),         # nor is a float, even a whole one
    ({"inner": {"flag": 1}}, ("inner.flag = 1", "true or false")),  # nor an int a bool
    ({"name": 5}, ("name = 5", "a string")),
    ({"limit": True}, ("limit = True",)),
    ({"mode": "medium"}, ("mode = 'medium'", "'fast', 'slow'")),
    ({"size": [1, 2, 3]}, ("size", "3 entries, not 2")),
    ({"size": 4}, ("size = 4", "a list of 2")),
    ({"steps": [1, "x"]}, ("steps[1] = 'x'", "a number")),
    ({"items": [{"gain": "no"}]}, ("items[0].gain = 'no'",)),
    ({"inner": 3}, ("inner must be a mapping",)),
    ({"extra": [1]}, ("extra = [1]", "a mapping")),
    ({"pair": [1, 2, 3]}, ("pair has 3 entries, Pair has 2", "write [a, b]")),
    ({"inner": [1, False]}, ("inner must be a mapping",)),  # no list form unless the class asks for one
])
def test_wrong_types_are_rejected_naming_the_key(values, needles):
    _fails(values, *needles)


def test_post_init_errors_name_the_file():
    @dataclass(frozen=True)
    class Checked:
        n: int = 1

        def __post_init__(self):
            positive(self, "n")

    with pytest.raises(InputError, match=r"^x\.yaml: n must be > 0, got 0"):
        build_config(Checked, {"n": 0}, file="x.yaml")


def test_a_programmer_error_is_not_an_input_error():
    with pytest.raises(TypeError):
        build_config(dict, {})
    with pytest.raises(ValueError):
        in_range(Inner(), 0, 1, "gain", bounds="<>")


@dataclass
class Numbers:
    a: float = 1.0
    b: float = 0.0
    c: int = 5
    kind: Literal["x", "y"] = "x"


@pytest.mark.parametrize("check, needle", [
    (lambda n: positive(n, "a", "b"), "b must be > 0, got 0.0"),
    (lambda n: above(n, 1.0, "a"), "a must be > 1.0, got 1.0"),
    (lambda n: at_least(n, 6, "c"), "c must be >= 6, got 5"),
    (lambda n: in_range(n, 0.0, 1.0, "a", bounds="[)"), "a must be in [0.0, 1.0), got 1.0"),
    (lambda n: in_range(n, 0.0, 1.0, "b", bounds="(]"), "b must be in (0.0, 1.0], got 0.0"),
    (lambda n: one_of(n, "c", choices=(1, 2)), "unknown c 5"),
    (lambda n: one_of(Numbers(kind="z"), "kind", what="mode"), "unknown mode 'z'"),
    (lambda n: require(False, "a and b disagree"), "a and b disagree"),
])
def test_the_checks_name_the_field(check, needle):
    with pytest.raises(InputError) as err:
        check(Numbers())
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_the_checks_pass_good_values_and_reject_nan():
    n = Numbers()
    positive(n, "a", "c")
    non_negative(n, "b")
    in_range(n, 0.0, 1.0, "a", "b")
    one_of(n, "kind")  # choices from the Literal annotation
    n.a = float("nan")
    for check in (lambda: positive(n, "a"), lambda: non_negative(n, "a"), lambda: in_range(n, 0, 2, "a")):
        with pytest.raises(InputError, match="a must be"):
            check()


def test_base_inheritance_merges_and_refuses_cycles(tmp_path):
    (tmp_path / "parent.yaml").write_text("a: {x: 1, y: 2}\nb: [1, 2]\n")
    (tmp_path / "child.yaml").write_text("base: parent.yaml\na: {y: 3}\nb: [4]\n")
    assert read_yaml(tmp_path / "child.yaml", "config", bases=True) == {"a": {"x": 1, "y": 3}, "b": [4]}
    assert read_yaml(tmp_path / "child.yaml", "config") == {"base": "parent.yaml", "a": {"y": 3}, "b": [4]}
    (tmp_path / "loop.yaml").write_text("base: loop.yaml\n")
    with pytest.raises(InputError, match="inherits itself"):
        read_yaml(tmp_path / "loop.yaml", "config", bases=True)
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(InputError, match="must be a mapping"):
        read_yaml(tmp_path / "list.yaml", "config")
    with pytest.raises(InputError, match="config not found"):
        read_yaml(tmp_path / "none.yaml", "config")


# --- every shipped YAML loads through its loader --------------------------------------------------

CONFIGS = config_root()


def _load(path: Path):
    kind, name = path.parent.name, path.stem
    if kind == "train":
        from jointgeo.config import load_train_config
        return load_train_config(path)
    if kind == "eval":
        if name == "metrics":
            from eval.config import load_metrics_config
            return load_metrics_config(path)
        from eval.suite_config import load_suite_config
        return load_suite_config(path)
    if kind == "backend":
        from vo_app.backend.ba_config import load_ba_config
        from vo_app.backend.config import load_backend_config
        return {"gtsam": load_backend_config, "gtsam_ba": load_ba_config}[name](path)
    if kind == "model":
        from jointgeo.factory import load_model_config
        return load_model_config(path)
    if kind == "sources":
        from vo_core.sources.association import load_association_config
        return load_association_config(path)
    if kind == "run":
        if name == "synthetic":
            from vo_core.synthetic import SyntheticConfig
            return SyntheticConfig.from_yaml(path)
        from baselines.colmap_vo import ColmapConfig
        from baselines.opencv_vo import KltConfig, OrbConfig, load_config
        from baselines.orb_map import OrbMapConfig
        from vo_app.frontends.hybrid import HybridConfig
        from vo_app.frontends.learned import LearnedConfig
        classes = {"orb": OrbConfig, "klt": KltConfig, "orb-map": OrbMapConfig, "colmap": ColmapConfig,
                   "learned": LearnedConfig, "hybrid": HybridConfig}
        return load_config(classes[name], path, preset_for=name)
    raise AssertionError(f"no loader known for {path}")


@pytest.mark.parametrize("path", sorted(CONFIGS.glob("*/*.yaml")), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shipped_yaml_loads(path):
    assert _load(path) is not None
