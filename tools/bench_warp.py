"""Benchmark section `warp`: boundary matching, MVC warp (fast vs exact, and the far field at every
pixel without the interior interpolation) and holes per side.

Person mask: the template's own silhouette widened like clothes (dilated, plus a skirt),
shifted a few pixels, at person heights of about 512 and 1024 pixels.
"""

from __future__ import annotations

import time

import cv2
import numpy as np


def _scene(size: int):
    from exporter.body.template import load_template
    from exporter.character import PhotoCamera
    from exporter.maps import render

    body = load_template().shape()
    lo, hi = body.points.min(0), body.points.max(0)
    dist = 4.0
    focal = 0.9 * size * dist / (hi[1] - lo[1])
    m = np.eye(4)
    m[:3, 3] = [0.0, (lo[1] + hi[1]) / 2, dist]
    cam = PhotoCamera(size, size, focal, (size / 2, size / 2), m)
    front = render(body.points, body.faces, cam, "front")
    back = render(body.points, body.faces, cam, "back")
    k = max(3, size // 60) | 1
    person = cv2.dilate(front.mask.astype(np.uint8), np.ones((k, k), np.uint8))
    rows = np.nonzero(front.mask.any(1))[0]
    y0 = int(rows[0] + 0.55 * (rows[-1] - rows[0]))
    y1 = int(rows[0] + 0.75 * (rows[-1] - rows[0]))
    c = size // 2
    skirt = np.array(
        [[c - size // 20, y0], [c + size // 20, y0], [c + size // 9, y1], [c - size // 9, y1]]
    )
    cv2.fillPoly(person, [skirt.astype(np.int32)], 1)
    person = np.roll(person.astype(bool), max(1, size // 170), axis=1)
    return body, front, back, person


def _time(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def _one(size: int) -> dict:
    from exporter.warp import match_parts, mvc_warp_mask, warp_part, warp_skin

    body, front, back, person = _scene(size)
    warp_part(front, person)  # warm-up
    wf, t_front = _time(lambda: warp_part(front, person))
    _, t_back = _time(lambda: warp_part(back, person, reuse=wf))
    (poly, tpoly, phi, ks), t_match = _time(lambda: match_parts(person, front.mask))
    fast, t_fast = _time(lambda: mvc_warp_mask(person, poly, tpoly[phi]))
    exact, t_exact = _time(lambda: mvc_warp_mask(person, poly, tpoly[phi], theta=0))
    err = np.linalg.norm(fast - exact, axis=-1)[person]
    # The far-field fast path at every pixel (no interior interpolation), for comparison.
    every, t_every = _time(lambda: mvc_warp_mask(person, poly, tpoly[phi], interior_px=np.inf))
    err_every = np.linalg.norm(every - exact, axis=-1)[person]
    rows, cols = np.nonzero(person)
    _, t_skin = _time(lambda: warp_skin(wf, front, body.skin, rows, cols))
    return {
        "person_pixels": int(person.sum()),
        "boundary_samples": [len(poly), len(tpoly)],
        "kappa_samples": ks,
        "warp_front_s": round(t_front, 4),
        "warp_back_reuse_s": round(t_back, 4),
        "match_s": round(t_match, 4),
        "mvc_fast_s": round(t_fast, 4),
        "mvc_exact_s": round(t_exact, 4),
        "mvc_fast_err_max_px": round(float(err.max()), 4),
        "mvc_fast_err_p99_px": round(float(np.percentile(err, 99)), 4),
        "mvc_fast_err_mean_px": round(float(err.mean()), 5),
        "mvc_every_pixel_s": round(t_every, 4),
        "mvc_every_pixel_err_max_px": round(float(err_every.max()), 4),
        "mvc_every_pixel_err_mean_px": round(float(err_every.mean()), 5),
        "hole_pixels": int(wf.holes.sum()),
        "skin_all_pixels_s": round(t_skin, 4),
    }


def run() -> dict:
    return {str(size): _one(size) for size in (512, 1024)}


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))
