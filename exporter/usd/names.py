"""Prim and variant names made from user text (clip names come from BVH file names)."""

from __future__ import annotations

from pxr import Tf


def prim_name(name: str, fallback: str) -> str:
    """A valid USD prim name for `name` (letters, digits, underscores, not starting with a
    digit); `fallback` when nothing usable is left."""
    clean = Tf.MakeValidIdentifier(name) if name else ""
    return clean if clean.strip("_") else fallback


def unique_prim_names(names: list[str], fallback: str) -> list[str]:
    """`prim_name` of each, suffixed `_2`, `_3`, ... where two would collide."""
    out: list[str] = []
    seen: set[str] = set()
    for n in names:
        base = prim_name(n, fallback)
        cand, k = base, 2
        while cand in seen:
            cand, k = f"{base}_{k}", k + 1
        seen.add(cand)
        out.append(cand)
    return out
