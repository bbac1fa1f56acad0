"""``cartseesaw lab``: serve the interactive web lab."""

from __future__ import annotations

import argparse
import sys

from ._common import add_command

EXAMPLES = """  cartseesaw lab                      # http://127.0.0.1:8050, the ideal virtual rig
  cartseesaw lab --open               # and open it in the browser
  cartseesaw lab --rig pneumatic --port 8060
  cartseesaw lab --max-sessions 4
"""
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
LAB_RIGS = {"paper": "ideal", "pneumatic": "pneumatic"}
"""The presets the lab offers, and the name of the lab's rig for each."""
LEGACY_RIGS = {"virtual": "paper"}
"""Old spellings of ``--rig``, from when it named the rig kind: still accepted, with a note."""


def register(sub: argparse._SubParsersAction) -> None:
    """Add the subcommand."""
    p = add_command(sub, "lab", "serve the interactive web lab in the browser", EXAMPLES)
    p.add_argument("--host", default="127.0.0.1", help="address to listen on")
    p.add_argument("--port", type=int, default=8050, help="TCP port")
    p.add_argument(
        "--rig",
        default="paper",
        metavar="PRESET",
        help="rig preset new sessions start on, each a virtual rig: paper (Table I, ideal force "
        "actuator) or pneumatic (the realistic rig)",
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
            "hardware with the real-time runner, 'cartseesaw run --backend nidaq', which has the "
            "watchdog and limits a real rig needs (use --rig paper or pneumatic here)"
        )
    if args.rig in LEGACY_RIGS:
        print(
            f"cartseesaw: note: 'lab --rig {args.rig}' is now 'lab --rig "
            f"{LEGACY_RIGS[args.rig]}'; --rig names the rig preset in every command",
            file=sys.stderr,
        )
        args.rig = LEGACY_RIGS[args.rig]
    if args.rig not in LAB_RIGS:
        raise field_error("--rig", args.rig, f"a preset the lab offers: {', '.join(LAB_RIGS)}")
    import uvicorn

    from ..app.server import create_app
    from ..app.session import LabConfig, available_rigs

    rig = LAB_RIGS[args.rig]
    if rig not in available_rigs():
        raise field_error(
            "--rig", args.rig, f"one of the rigs this build has: {', '.join(available_rigs())}"
        )
    config = LabConfig(max_sessions=args.max_sessions, default_rig=rig)
    check_listen(args.host, args.port)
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


def check_listen(host: str, port: int) -> None:
    """Bind ``host:port`` once and let it go, so a taken port or a bad host is a one-line error.

    Done before the lab prints "serving", with ``SO_REUSEADDR`` as uvicorn binds, so it fails
    exactly when uvicorn would.
    """
    import socket

    from ..errors import field_error

    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
    except (socket.gaierror, UnicodeError) as exc:
        raise field_error(
            "--host", host, "an address of this machine, e.g. 127.0.0.1", hint=str(exc)
        ) from None
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(address)
        except OSError as exc:
            import errno

            if exc.errno == errno.EADDRINUSE:
                raise field_error(
                    "--port",
                    port,
                    "a free TCP port",
                    hint=f"{host}:{port} is in use; choose another --port",
                ) from None
            raise field_error(
                "--host", host, "an address of this machine to listen on", hint=exc.strerror or ""
            ) from None
