"""Decimation gives the same meshes whether part meshes are decimated one by one or side by
side in threads (fast-simplification keeps its mesh in process-wide state)."""

from __future__ import annotations

import numpy as np
import trimesh

from exporter.surface.decimate import decimate
from exporter.threads import thread_map


def _spheres() -> list[tuple[np.ndarray, np.ndarray, int]]:
    out = []
    for i, level in enumerate((4, 5, 4, 5, 4, 5)):
        s = trimesh.creation.icosphere(subdivisions=level, radius=1.0 + 0.1 * i)
        out.append((np.asarray(s.vertices), np.asarray(s.faces), len(s.faces) // (3 + i)))
    return out


def test_decimations_side_by_side_match_the_serial_ones():
    jobs = _spheres()
    serial = [decimate(p, f, n) for p, f, n in jobs]
    for _ in range(3):
        side_by_side = thread_map(decimate, *zip(*jobs, strict=True))
        for (p0, f0, m0), (p1, f1, m1) in zip(serial, side_by_side, strict=True):
            assert np.array_equal(p0, p1) and np.array_equal(f0, f1) and np.array_equal(m0, m1)
