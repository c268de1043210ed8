"""Suite YAMLs: the shipped one resolves against the shared data; bad ones are one-line errors."""

from pathlib import Path

import pytest

from eval.suite_config import load_suite_config
from vo_core.errors import InputError


def test_shipped_clips_suite_resolves(repo_root, shared_data):
    cfg = load_suite_config(repo_root / "configs" / "eval" / "clips.yaml", data_root=shared_data)
    assert [s.name for s in cfg.sequences] == ["kitti00_f000-150", "synthetic_120"]
    assert [m.label for m in cfg.methods] == ["orb", "klt"] and cfg.metrics.trajectory.align == "7dof"
    spec = cfg.sequences[0].open_source.args[0]
    assert Path(spec["images"]).is_dir() and Path(spec["gt"]).is_file() and Path(spec["calib"]).is_file()
    # without --data-root the YAML's own data_root (beside the checkout) is used
    own = load_suite_config(repo_root / "configs" / "eval" / "clips.yaml")
    assert Path(own.sequences[0].open_source.args[0]["images"]).resolve() == Path(spec["images"]).resolve()


def test_bad_suite_files(tmp_path):
    p = tmp_path / "s.yaml"
    for text, phrase in (("name: x\nmethods: [orb]\n", "no sequences"),
                         ("name: x\nmethod: [orb]\nsequences: [{name: a}]\n", "unknown key"),
                         ("methods: [orb]\nsequences: [{name: a, imagez: b}]\n", "unknown key"),
                         ("methods: [orb]\nsequences: [{images: b}]\n", "needs a 'name'"),
                         (": : :\n", "not valid YAML")):
        p.write_text(text)
        with pytest.raises(InputError, match=phrase):
            load_suite_config(p)
    with pytest.raises(InputError, match="not found"):
        load_suite_config(tmp_path / "none.yaml")


def test_unknown_names_in_a_suite_file_stop_it_before_the_first_run(tmp_path):
    """eval describes a suite; the runner knows this build's front and back ends and checks every name first."""
    from vo_app.suite import check_methods

    p = tmp_path / "s.yaml"
    for text, phrase in (("methods: [orb]\nbackends: [ceres]\nsequences: [{name: a}]\n", "unknown back end"),
                         ("methods: [orb, klttt]\nsequences: [{name: a}]\n", "unknown front end")):
        p.write_text(text)
        with pytest.raises(InputError, match=phrase):
            check_methods(load_suite_config(p).methods)


def test_synthetic_sequence_takes_scene_parameters(tmp_path):
    """A held-out synthetic drive (another seed) is a suite sequence like any other source."""
    import numpy as np

    from eval.suite_config import load_suite_config

    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: s\nmethods: [orb]\nsequences:\n"
                   "  - name: default\n    max_frames: 12\n"
                   "  - name: heldout\n    synthetic: {seed: 5, num_frames: 12}\n")
    default, heldout = (s.open_source() for s in load_suite_config(cfg).sequences)
    assert heldout.config.seed == 5 and len(heldout) == 12 and len(default) == 12
    assert not np.allclose(heldout.ground_truth(), default.ground_truth())


def test_shipped_comparison_suite_loads():
    from pathlib import Path

    from eval.suite_config import load_suite_config

    path = Path(__file__).resolve().parents[1] / "configs" / "eval" / "comparison.yaml"
    cfg = load_suite_config(path)
    assert [s.name for s in cfg.sequences] == ["kitti00_f000-150", "kitti01_f000-050", "kitti03_f301-800",
                                             "synthetic_heldout_120"]
    assert {m.label for m in cfg.methods} >= {"orb", "klt", "colmap", "learned", "hybrid", "orb+gtsam", "hybrid+gtsam"}


def test_unreadable_suite_or_metrics_yaml_is_one_line(tmp_path, monkeypatch):
    import pathlib

    from eval.config import load_metrics_config

    cfg = tmp_path / "s.yaml"
    cfg.write_text("name: x\n")
    real = pathlib.Path.read_text

    def deny(self, *a, **k):  # tests run as root, where chmod does not stop reads
        if self == cfg:
            raise PermissionError(13, "Permission denied")
        return real(self, *a, **k)

    monkeypatch.setattr(pathlib.Path, "read_text", deny)
    for load, what in ((load_suite_config, "suite config"), (load_metrics_config, "metrics config")):
        with pytest.raises(InputError, match=f"cannot read the {what} .*Permission denied") as e:
            load(cfg)
        assert "\n" not in str(e.value)
