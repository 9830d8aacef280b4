"""`wakeup edit PHOTO --out DIR`: a local web page to correct the automatic analysis.

Runs the analysis (from --annotations / --mask when given), then serves an editor on
127.0.0.1: drag keypoints, paint the person mask and the body label map, fit the template and
re-pose it by dragging joints, choose clips, still parts and the back texture. Save writes
DIR/subject.json, mask.png, labels.png and pose.json and shows the `wakeup build` command
that uses them (or Build runs it into DIR/build/). Stop with Ctrl-C.
"""

from __future__ import annotations

import argparse
import webbrowser
from pathlib import Path

from exporter.cli.common import add_photo_arguments, check_person_option
from exporter.errors import UsageError


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "edit", help="web editor to correct keypoints, mask, labels and pose",
        description=__doc__.splitlines()[0],
    )  # fmt: skip
    add_photo_arguments(p)
    p.add_argument("--out", type=Path, required=True, help="folder the corrections are saved in")
    p.add_argument("--port", type=int, default=0, help="port on 127.0.0.1 (default: any free one)")
    p.add_argument("--no-open", action="store_true", help="do not open a browser")
    p.add_argument("--verbose", action="store_true", help="log every request")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from exporter.editor import EditorServer, open_session

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be 0 to 65535, got {args.port}")
    check_person_option(args)
    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {args.out} is a file; give a folder")
    session = open_session(args.photo, args.out, args.annotations, args.mask, args.person)
    server = EditorServer(session, port=args.port, verbose=args.verbose)
    print(f"wakeup edit: {server.url}  (saving into {args.out}/; Ctrl-C to stop)", flush=True)
    if not args.no_open:
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0
