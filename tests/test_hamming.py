"""The Hamming matcher's two engines (FAISS, OpenCV) give one answer: the ORB front ends' poses do not
depend on which one is installed."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.hamming import knn2_hamming
from baselines.opencv_vo import OrbConfig, detect_orb_bucketed, make_orb
from vo_core.sources.images import ImageFolderSource

pytest.importorskip("faiss")


@pytest.fixture(scope="module")
def kitti_descriptors(shared_data):
    frames = list(ImageFolderSource(shared_data / "kitti00_f000-150_gray"))
    orb = make_orb(OrbConfig())
    return [detect_orb_bucketed(frames[i].gray, orb, 2000, 8, 4)[1] for i in (10, 11, 14)]


def test_faiss_and_opencv_agree_on_real_orb_descriptors(kitti_descriptors):
    """Every distance and every nearest row equal on 2 × 2000 real queries (ties included: the two
    nearest of many queries share a distance)."""
    for query, train in ((kitti_descriptors[0], kitti_descriptors[1]), (kitti_descriptors[0], kitti_descriptors[2])):
        d_f, i_f = knn2_hamming(query, train, engine="faiss")
        d_o, i_o = knn2_hamming(query, train, engine="opencv")
        assert d_f.shape == d_o.shape == (len(query), 2)
        np.testing.assert_array_equal(d_f, d_o)
        np.testing.assert_array_equal(i_f[:, 0], i_o[:, 0])
        assert (d_o[:, 0] == d_o[:, 1]).sum() > 10  # ties were there to break
        assert np.all(d_f[:, 0] <= d_f[:, 1])


def test_ties_go_to_the_lower_train_row_in_both_engines():
    rng = np.random.default_rng(3)
    train = rng.integers(0, 256, (50, 32), dtype=np.uint8)
    train[40] = train[7]  # two identical rows: the nearest of their copy is row 7
    query = train[[7, 40, 3]].copy()
    for engine in ("faiss", "opencv"):
        dist, idx = knn2_hamming(query, train, engine=engine)
        assert idx[:, 0].tolist() == [7, 7, 3] and dist[:2].tolist() == [[0, 0], [0, 0]], engine


def test_an_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="unknown Hamming engine"):
        knn2_hamming(np.zeros((1, 32), np.uint8), np.zeros((2, 32), np.uint8), engine="flann")
