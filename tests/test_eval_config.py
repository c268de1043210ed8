"""The metrics YAML and its dataclass defaults agree, and bad configs are one-line errors."""

import dataclasses

import pytest
import yaml

from eval.config import DEFAULT_METRICS_YAML, MetricsConfig, load_metrics_config
from vo_core.errors import InputError


def test_yaml_mirrors_dataclass_defaults():
    data = yaml.safe_load(DEFAULT_METRICS_YAML.read_text())
    defaults = MetricsConfig()
    for section in ("trajectory", "flow", "depth"):
        d = dataclasses.asdict(getattr(defaults, section))
        assert set(data[section]) == set(d)
        for k, v in data[section].items():
            assert (tuple(v) if isinstance(v, list) else v) == pytest.approx(d[k]), (section, k)
    assert load_metrics_config() == defaults


def test_bad_configs(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text("trajectory: {alignn: 7dof}\n")
    with pytest.raises(InputError, match="unknown key"):
        load_metrics_config(p)
    p.write_text("trajectory: {align: sim3}\n")
    with pytest.raises(InputError, match="unknown alignment"):
        load_metrics_config(p)
    p.write_text("trajectory: {segment_lengths_m: [0, 100]}\n")
    with pytest.raises(InputError, match="positive"):
        load_metrics_config(p)
    assert load_metrics_config().with_align("scale").trajectory.align == "scale"
