"""The one atomic writer: a target is its old self or complete, with plain-open permissions."""

import os
import stat

import pytest

from vo_core.atomic import atomic_output, atomic_save, atomic_write_bytes, atomic_write_text


def test_writes_and_replaces(tmp_path):
    target = tmp_path / "sub" / "a.txt"
    atomic_write_text(target, "one\n")
    atomic_write_text(target, "two\n")
    assert target.read_text() == "two\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]  # no temporary left


def test_failure_keeps_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "ckpt.bin"
    atomic_write_bytes(target, b"old")
    with pytest.raises(RuntimeError):
        with atomic_output(target, "wb") as fh:
            fh.write(b"half")
            raise RuntimeError("killed while writing")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.bin"]


def test_keyboard_interrupt_also_cleans_up(tmp_path):
    target = tmp_path / "plot.png"
    with pytest.raises(KeyboardInterrupt):
        atomic_save(target, lambda name: (open(name, "wb").write(b"x"), (_ for _ in ()).throw(KeyboardInterrupt)))
    assert not any(tmp_path.iterdir())


def test_permissions_follow_the_umask_not_mkstemp(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "t.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "t.txt").stat().st_mode) == 0o644


def test_atomic_save_hands_a_file_name(tmp_path):
    target = tmp_path / "fig.svg"
    atomic_save(target, lambda name: open(name, "w").write("<svg/>"))
    assert target.read_text() == "<svg/>"


def test_only_whole_file_modes():
    with pytest.raises(ValueError, match="whole files"):
        with atomic_output("x", "a"):
            pass
