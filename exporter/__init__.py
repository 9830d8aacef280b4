"""wakeup: one photo of a person in, a game-engine-ready animated 3D character out."""

__version__ = "0.1.0"
