"""The registry: built-in front ends, plug-ins by entry point, and the options each declares."""

from __future__ import annotations

import sys
import textwrap

import numpy as np
import pytest

from eval.config import TrajectoryMetricsConfig
from eval.suite import SuiteSequence, parse_methods
from vo_app import registry
from vo_app.cli.run import frontend_options, build_parser
from vo_app.suite import run_suite
from vo_core.errors import InputError
from vo_core.sources.synthetic import SyntheticSource
from vo_core.synthetic import SyntheticConfig

PLUGIN = textwrap.dedent('''
    import numpy as np
    from vo_core.frontend import FrontEnd, StepResult

    class TruthFrontEnd(FrontEnd):
        """A user's front end: it reads the synthetic frames' ground truth."""
        name = "truth-vo"

        def reset(self):
            self.first = None

        def step(self, frame):
            T = frame.T_world_cam
            self.first = T if self.first is None else self.first
            return StepResult(frame.index, frame.timestamp, np.linalg.inv(self.first) @ T)
''')


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """A package installed the way pip installs one: its module and a dist-info with entry points."""
    (tmp_path / "my_vo_plugin.py").write_text(PLUGIN)
    info = tmp_path / "my_vo_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my-vo-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[monovo.frontends]\ntruth-vo = my_vo_plugin:TruthFrontEnd\n"
                                           "klt = my_vo_plugin:TruthFrontEnd\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield
    sys.modules.pop("my_vo_plugin", None)


def test_builtin_front_ends_are_listed_without_importing_them():
    before = set(sys.modules)
    names = registry.frontend_names()
    assert {"orb", "orb-map", "klt", "colmap", "learned", "hybrid"} <= set(names)
    assert not {m for m in set(sys.modules) - before if m.startswith(("torch", "pycolmap"))}


def test_a_plug_in_front_end_runs_in_a_suite_and_cannot_take_a_builtin_name(plugin):
    assert "truth-vo" in registry.frontend_names()
    assert registry.frontend_targets()["klt"] == registry.BUILTIN_FRONTENDS["klt"]
    source = lambda: SyntheticSource(SyntheticConfig(num_frames=20))  # noqa: E731
    rows = run_suite([SuiteSequence("drive", source)], parse_methods("truth-vo", "none"),
                     TrajectoryMetricsConfig(align="7dof"), progress_bar=False)
    assert rows[0].status == "ok", rows[0].note
    assert rows[0].evaluation.ate_rmse_m == pytest.approx(0.0, abs=1e-9)  # the ground truth, scored as such


def test_a_class_that_is_not_a_front_end_is_refused(plugin, monkeypatch):
    monkeypatch.setitem(registry.BUILTIN_FRONTENDS, "not-one", "numpy:ndarray")
    with pytest.raises(InputError, match="not a vo_core.frontend.FrontEnd"):
        registry.frontend_class("not-one")


def test_each_front_end_takes_the_flags_it_declares(tmp_path):
    parse = build_parser().parse_args
    assert frontend_options(parse(["--frontend", "hybrid", "--camera-height", "1.65"]), "hybrid", tmp_path) == {
        "device": "cpu", "camera_height_m": 1.65}
    assert frontend_options(parse(["--frontend", "klt", "--gt-scale"]), "klt", tmp_path) == {"gt_scale": True}
    assert frontend_options(parse(["--frontend", "colmap"]), "colmap", tmp_path) == {
        "work_dir": tmp_path / "colmap_work", "clean": False, "verbose": False}
    with pytest.raises(InputError, match="--camera-height is not an option of klt .*hybrid"):
        frontend_options(parse(["--frontend", "klt", "--camera-height", "1.65"]), "klt", tmp_path)
    with pytest.raises(InputError, match="--weights is not an option of orb .*learned or hybrid"):
        frontend_options(parse(["--frontend", "orb", "--weights", "w.pt"]), "orb", tmp_path)
    assert registry.frontends_taking("device") == ["learned", "hybrid"]
    assert np.isin(["orb", "klt", "orb-map"], registry.frontends_taking("gt_scale")).all()
