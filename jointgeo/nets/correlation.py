"""PWC-Net's cost volume in pure PyTorch (no CUDA extension, which users cannot build: ARFlow#20).

:func:`cost_volume` is computed as blocked matrix products (:func:`cost_volume_blocked`): per row offset
``dy``, image columns in blocks of 16, each block's features times the ``16 + 2r`` columns of ``f2`` it
can reach as one small matrix product, whose ``2r + 1`` diagonals are the displacements. A few dozen
large ops instead of the 81 products and channel means of the direct form
(:func:`cost_volume_per_displacement`, kept as the reference: equal to float rounding,
``tests/test_nets.py``). ``benchmarks/bench_cost_volume.py``, one thread, per-displacement time over
blocked at PWC's levels 2-6 of 208×64 and 416×128: torch forward 1.0-4.1×, forward and backward
1.6-2.8×, ONNX Runtime 1.8-3.0×; FlowNet's whole decoder at batch 1 (hybrid's forward flow) 1.34× /
1.38× with int8 convolutions (v1 10.0 → 7.5 ms, v2 44.1 → 32.0 ms), 1.1× in fp32, 1.0-1.1× in torch. A
whole training step does not notice (``bench_train``, lite, 416×128, batch 4: 4.6-5.0 s a step either way).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["cost_volume", "cost_volume_per_displacement", "cost_volume_blocked"]

#: Columns per block of :func:`cost_volume_blocked`: 8, 16 and 32 measured alike in ONNX Runtime's
#: decoder (v1, batch 1: 17.5 / 16.2 / 17.6 ms), 16 the best of them.
BLOCK_COLUMNS = 16


def cost_volume(f1: torch.Tensor, f2: torch.Tensor, search_range: int = 4) -> torch.Tensor:
    """Correlation of ``f1`` with ``f2`` shifted by every displacement in ``[−r, r]²``.

    Args:
        f1, f2: ``B×C×H×W`` feature maps (``f2`` already warped towards ``f1``).
    Returns:
        ``B×(2r+1)²×H×W``; channel ``(dy + r)·(2r+1) + (dx + r)`` holds
        ``mean_c f1[c, y, x] · f2[c, y + dy, x + dx]`` (zero outside ``f2``). The mean over channels (not
        the sum) keeps the scale independent of the pyramid level's width, as in PWC-Net.

    Computed as :func:`cost_volume_blocked` (module docstring).
    """
    return cost_volume_blocked(f1, f2, search_range)


def cost_volume_per_displacement(f1: torch.Tensor, f2: torch.Tensor, search_range: int = 4) -> torch.Tensor:
    """:func:`cost_volume` as one product per displacement over a zero-padded ``f2`` (never more than one
    ``B×C×H×W`` temporary)."""
    B, C, H, W = f1.shape
    r = search_range
    f2p = F.pad(f2, (r, r, r, r))
    return torch.stack([(f1 * f2p[:, :, dy:dy + H, dx:dx + W]).mean(dim=1)
                        for dy in range(2 * r + 1) for dx in range(2 * r + 1)], dim=1)


def cost_volume_blocked(f1: torch.Tensor, f2: torch.Tensor, search_range: int = 4,
                        block: int = BLOCK_COLUMNS) -> torch.Tensor:
    """:func:`cost_volume` as blocked matrix products.

    For a row offset ``dy`` and a block of ``b`` columns starting at ``x0``, ``f1``'s ``b×C`` block times
    ``f2``'s ``C×(b+2r)`` window (row ``y + dy``, columns ``x0 − r … x0 + b + r − 1``) holds every
    product of the block; the displacement ``dx`` of column ``x0 + i`` is entry ``(i, i + dx + r)``,
    and laid out flat with one more column per row (``b + 2r + 1``) those diagonals become the first
    ``2r + 1`` columns: a pad and a reshape, no gather. Blocks narrower than ``2r`` are widened to it
    (a window reaches into the next block only).
    """
    # Python ints: traced for ONNX, sizes taken from tensors would export ceil division as truncation.
    B, C, H, W = (int(v) for v in f1.shape)
    r = int(search_range)
    b = max(int(block), 2 * r)
    D, L = 2 * r + 1, b + 2 * r
    n_blocks = -(-W // b)
    Wb = n_blocks * b
    a = F.pad(f1, (0, Wb - W)).permute(0, 2, 3, 1).reshape(B, H, n_blocks, b, C)  # B×H×n×b×C
    # f2 padded by r around, and on the right to n+1 whole blocks (the last window's 2r extra columns).
    f2p = F.pad(f2, (r, Wb - W + b + r, r, r))[..., :(n_blocks + 1) * b]           # B×C×(H+2r)×(n+1)b
    rows_dy = []
    for dy in range(D):
        rows = f2p[:, :, dy:dy + H].reshape(B, C, H, n_blocks + 1, b).permute(0, 2, 3, 1, 4)  # B×H×(n+1)×C×b
        windows = torch.cat([rows[:, :, :n_blocks], rows[:, :, 1:, :, :2 * r]], dim=4)       # B×H×n×C×L
        products = torch.matmul(a, windows)                                                  # B×H×n×b×L
        flat = F.pad(products.reshape(B, H, n_blocks, b * L), (0, b))                        # one more per row
        rows_dy.append(flat.reshape(B, H, n_blocks, b, L + 1)[..., :D])                      # B×H×n×b×D (dx)
    volume = torch.stack(rows_dy, dim=4).reshape(B, H, Wb, D * D)[:, :, :W]                  # channel dy·D + dx
    return volume.permute(0, 3, 1, 2) * (1.0 / C)
