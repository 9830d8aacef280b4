"""The local three.js viewer: `wakeup view ASSET` (see server.py and static/)."""

from exporter.viewer.server import ViewerAsset, ViewerServer, find_three, prepare

__all__ = ["ViewerAsset", "ViewerServer", "find_three", "prepare"]
