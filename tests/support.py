"""Small helpers shared by several test modules (not a test module itself)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vo_core.pose import make_pose, so3_exp


def deny(monkeypatch, method: str, target: Path) -> None:
    """``Path.<method>`` (``read_text``, ``read_bytes``, ...) of ``target`` raises PermissionError for
    the rest of the test, as for a file this user may not read (root reads anything, so chmod cannot)."""
    original = getattr(Path, method)

    def denied(self, *a, **k):
        if Path(self) == target:
            raise PermissionError(13, "Permission denied", str(self))
        return original(self, *a, **k)
    monkeypatch.setattr(Path, method, denied)


def turning_drive(n: int, yaw_amplitude: float, yaw_rate: float, step) -> np.ndarray:
    """N×4×4 ``T_world_cam`` of a drive that moves ``step`` (camera frame) per frame and turns by
    ``yaw_amplitude · sin(yaw_rate · k)`` rad at frame k; the first pose is the identity."""
    poses, T = [], np.eye(4)
    for k in range(n):
        poses.append(T.copy())
        T = T @ make_pose(so3_exp([0.0, yaw_amplitude * np.sin(yaw_rate * k), 0.0]), step)
    return np.stack(poses)
