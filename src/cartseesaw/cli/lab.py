"""``cartseesaw lab``: serve the interactive web lab."""

from __future__ import annotations

import argparse
import sys

from ._common import add_command

EXAMPLES = """  cartseesaw lab                      # http://127.0.0.1:8050, the ideal virtual rig
  cartseesaw lab --open               # and open it in the browser
  cartseesaw lab --rig pneumatic --port 8060
  cartseesaw lab --max-sessions 4
  cartseesaw lab --rig-file fitted.toml    # a fitted rig, offered as 'fitted'
"""
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
RIG_CHOICES = ("virtual", "pneumatic", "nidaq")
FITTED_RIG = "fitted"
"""Lab rig (and preset) name of a --rig-file rig, within this lab process."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = add_command(sub, "lab", "serve the interactive web lab in the browser", EXAMPLES)
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=8050, help="TCP port")
    p.add_argument(
        "--rig",
        choices=RIG_CHOICES,
        default="virtual",
        help="rig new sessions start on: the ideal virtual rig, the pneumatic virtual rig, "
        "or the NI-DAQ hardware",
    )
    p.add_argument(
        "--rig-file",
        metavar="FILE",
        help="a rig preset file (fitted.toml from 'cartseesaw identify'): new sessions start on "
        "it, offered as the lab rig 'fitted'",
    )
    p.add_argument("--max-sessions", type=int, default=12, help="browser sessions at once")
    p.add_argument("--open", action="store_true", help="open the lab in the web browser")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted."""
    from ..errors import DependencyNotInstalled, field_error, require_extra

    require_extra("fastapi", "app")
    require_extra("uvicorn", "app")
    if not 0 < args.port < 65536:
        raise field_error("--port", args.port, "a TCP port in 1..65535")
    if args.max_sessions < 1:
        raise field_error("--max-sessions", args.max_sessions, "an integer >= 1")
    if args.rig == "nidaq":
        raise DependencyNotInstalled(
            "--rig nidaq: the lab runs virtual rigs only (one per browser tab); drive the "
            "hardware with the real-time runner, 'cartseesaw run', which has the watchdog and "
            "limits a real rig needs (use --rig virtual or pneumatic here)"
        )
    import uvicorn

    from ..app.server import create_app
    from ..app.session import LabConfig, available_rigs

    rig = {"virtual": "ideal", "pneumatic": "pneumatic"}[args.rig]
    if args.rig_file:
        import dataclasses

        from ..app import session as lab_session
        from ..identification.rigfile import load_rig_file
        from ..params import register_preset

        register_preset(dataclasses.replace(load_rig_file(args.rig_file), name=FITTED_RIG))
        lab_session.RIGS[FITTED_RIG] = FITTED_RIG
        rig = FITTED_RIG
    if rig not in available_rigs():
        raise field_error(
            "--rig", args.rig, f"one of the rigs this build has: {', '.join(available_rigs())}"
        )
    config = LabConfig(max_sessions=args.max_sessions, default_rig=rig)
    if args.host not in LOCAL_HOSTS:
        print(
            f"cartseesaw: warning: the lab listens on {args.host}, not only on this machine: "
            "anyone who can reach it can drive its rigs (it has no login)",
            file=sys.stderr,
        )
    url = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}/"
    print(f"cartseesaw lab: serving {url} (Ctrl+C stops)", flush=True)
    if args.open:
        import threading
        import webbrowser

        threading.Timer(1.0, webbrowser.open, args=(url,)).start()
    uvicorn.run(
        create_app(config),
        host=args.host,
        port=args.port,
        log_level="warning",
        ws="websockets-sansio",
    )
    return 0
