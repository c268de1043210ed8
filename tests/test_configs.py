"""The presets' one root, in a checkout and in a regular install."""

import sys

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

from vo_core import configs


def test_checkout_presets_are_found(repo_root):
    assert configs.config_root() == repo_root / "configs"
    assert configs.config_path("train", "finetune.yaml").is_file()


def test_installed_presets_are_found_without_a_checkout(monkeypatch, tmp_path):
    """A regular install has no configs/ beside the packages: the data files under the prefix serve."""
    monkeypatch.setattr(configs, "_CHECKOUT", tmp_path / "no-checkout")
    assert configs.config_root() == configs._INSTALLED == (configs.Path(sys.prefix) / "share" / "monovo" / "configs")


def test_every_preset_folder_ships_as_data(repo_root):
    """pyproject's data-files name every configs/ folder that holds YAML, so no preset is left out of a wheel."""
    data_files = tomllib.loads((repo_root / "pyproject.toml").read_text())["tool"]["setuptools"]["data-files"]
    shipped = {dest.rsplit("/", 1)[-1]: globs for dest, globs in data_files.items()}
    folders = {p.parent.name for p in (repo_root / "configs").glob("*/*.yaml")}
    assert set(shipped) == folders
    for name in folders:
        assert shipped[name] == [f"configs/{name}/*.yaml"]
    assert not list((repo_root / "configs").glob("*.yaml")) and not list((repo_root / "configs").glob("*/*/*.yaml"))


@pytest.mark.slow
def test_a_built_wheel_carries_the_presets(repo_root, tmp_path):
    import subprocess
    import zipfile

    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(tmp_path), str(repo_root)], check=True)
    (wheel,) = tmp_path.glob("monovo-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    for rel in ("train/finetune.yaml", "run/hybrid.yaml", "eval/metrics.yaml", "backend/gtsam.yaml"):
        assert any(n.endswith(f".data/data/share/monovo/configs/{rel}") for n in names), rel
