"""The correction editor (Photo Wake-Up "User interface"): a local web page over a photo.

`open_session(photo, out, annotations=None, mask=None) -> EditorSession` runs the automatic
analysis; `EditorServer(session)` serves the page and its JSON API on 127.0.0.1. The page
edits keypoints, the person mask, the body label map and the fitted pose, and saves
`subject.json`, `mask.png`, `labels.png` and `pose.json` for `wakeup build`.
"""

from exporter.editor.pose import read_pose
from exporter.editor.server import EditorServer, open_session
from exporter.editor.session import EditorSession
from exporter.occlusion.label_image import PALETTE, read_labels

__all__ = ["PALETTE", "EditorServer", "EditorSession", "open_session", "read_labels", "read_pose"]
