"""USD output and input of a `Character`: a UsdSkel stage as `.usda`, `.usdc` or `.usdz`.

Nothing else in the project talks to the USD API for characters; other rooms hand a
`Character` to `write_character` and get one back from `read_character`.
"""

from exporter.usd.options import ExportOptions
from exporter.usd.reader import read_character
from exporter.usd.writer import write_character

__all__ = ["ExportOptions", "read_character", "write_character"]
