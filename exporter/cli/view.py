"""`wakeup view ASSET`: show a character in a local three.js page (served on 127.0.0.1)."""

from __future__ import annotations

import argparse
import sys
import webbrowser


def add(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="show a .glb/.usdz character in a local browser viewer",
        description="Serve a local three.js viewer for ASSET (a .glb, a USD file through its "
        ".glb sibling, or a build folder) on 127.0.0.1 and print its URL: clip menu, orbit "
        "camera, skeleton toggle, and the photo's background.png (beside the asset) seen from "
        "the photo camera.",
    )
    p.add_argument("asset", help="the character: .glb, .usdz, .usda, .usdc, or a build folder")
    p.add_argument(
        "--port", type=int, default=8765, help="port on 127.0.0.1 (default 8765; 0 = any free port)"
    )
    p.add_argument(
        "--no-open", action="store_true", help="do not open a browser, only print the URL"
    )
    p.add_argument("--verbose", action="store_true", help="log every request")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from exporter.errors import UsageError
    from exporter.viewer import ViewerServer, prepare

    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port {args.port} is not a port number (0-65535)")
    server = ViewerServer(prepare(args.asset), port=args.port, verbose=args.verbose)
    print(f"wakeup view: {server.url}  (Ctrl+C to stop)", flush=True)
    if not args.no_open:
        webbrowser.open(server.url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("wakeup view: stopped", file=sys.stderr)
    finally:
        server.server_close()
    return 0
