"""The template body: MakeHuman mesh, `game_engine` rig, macro shapes, skinning (and fitting).

Public names: `load_template`, `Template`, `Body`, `ShapeParams` (from `template`),
`PART_NAMES` (from `parts`) and the functions of `skinning`.
"""

from exporter.body.macros import ShapeParams
from exporter.body.parts import PART_NAMES
from exporter.body.template import Body, Template, load_template

__all__ = ["PART_NAMES", "Body", "ShapeParams", "Template", "load_template"]
