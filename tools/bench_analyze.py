"""Benchmark of photo analysis (`tools/bench.py analyze`): seconds per stage at 512-2048 px.

The shipped 512 px photo (`pifu_ryota`) is upscaled to each size, written as PNG, and analysed
end to end; the stages are also timed one by one (best of `repeats`). Prints/returns JSON.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import cv2

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
SIZES = (512, 1024, 2048)


def _best(fn, repeats: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def run(repeats: int = 3, sizes: tuple[int, ...] = SIZES) -> dict:
    """Timings in seconds per size: decode, detect, refine, background, total analyze."""
    from exporter.photo import mask as mk
    from exporter.photo.analyze import analyze
    from exporter.photo.detect import default_backend
    from exporter.photo.image import analysis_scale, read_photo, resize
    from exporter.photo.keypoints import scaled
    from exporter.texture.background import background_plate

    source = read_photo(DATA / "photos" / "pifu_ryota" / "image.png").image
    backend = default_backend()
    backend.detect(resize(source, 1.0))  # load the models outside the timings
    results: dict = {"photo": "pifu_ryota upscaled", "repeats": repeats, "sizes": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for size in sizes:
            img = cv2.resize(source, (size, size), interpolation=cv2.INTER_CUBIC)
            path = Path(tmp) / f"photo_{size}.png"
            cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            t_read, photo = _best(lambda p=path: read_photo(p), repeats)
            s = analysis_scale(photo.size)
            work = resize(photo.image, s)
            t_detect, people = _best(lambda w=work: backend.detect(w), repeats)
            cand = people[0]
            kp = scaled(cand.keypoints, 1.0)

            def refine(w=work, c=cand, k=kp, full=photo.size):
                m = mk.grabcut_refine(w, c.probability, k)
                return mk.upsample(mk.clean(m, k, c.probability), full)

            t_refine, mask = _best(refine, repeats)
            t_plate, _ = _best(lambda i=photo.image, m=mask: background_plate(i, m), repeats)
            t_total, _ = _best(lambda p=path: analyze(p), repeats)
            results["sizes"][str(size)] = {
                "analysis_px": int(max(work.shape[:2])),
                "decode_s": round(t_read, 4),
                "detect_s": round(t_detect, 4),
                "refine_s": round(t_refine, 4),
                "background_plate_s": round(t_plate, 4),
                "analyze_total_s": round(t_total, 4),
            }
    return results


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
