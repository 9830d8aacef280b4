"""glTF 2.0 binary (.glb) export and import of a `Character`.

`write_glb(character, path)` writes the skinned, textured, animated character;
`read_glb(path)` reads such a file (ours or a compatible one) back into a `Character`.
"""

from exporter.gltf.reader import read_glb
from exporter.gltf.writer import glb_bytes, write_glb

__all__ = ["glb_bytes", "read_glb", "write_glb"]
