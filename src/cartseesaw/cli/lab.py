"""``cartseesaw lab``: serve the interactive web lab."""

from __future__ import annotations

import argparse
import sys

from ._common import add_command

EXAMPLES = """  cartseesaw lab                      # http://127.0.0.1:8050, the ideal virtual rig
  cartseesaw lab --open               # and open it in the browser
  cartseesaw lab --rig pneumatic --port 8060
  cartseesaw lab --max-sessions 4
  cartseesaw lab --classroom --host 192.168.1.20 --max-sessions 30   # a class on the room's network
  cartseesaw lab --rig-file fitted.toml    # a fitted rig, offered as 'fitted'
"""
LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
LAB_RIGS = {"paper": "ideal", "pneumatic": "pneumatic"}
"""The presets the lab offers, and the name of the lab's rig for each."""
LEGACY_RIGS = {"virtual": "paper"}
"""Old spellings of ``--rig``, from when it named the rig kind: still accepted, with a note."""
FITTED_RIG = "fitted"
"""Lab rig (and preset) name of a --rig-file rig, within this lab process."""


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
    p.add_argument(
        "--rig-file",
        metavar="FILE",
        help="a rig preset file (fitted.toml from 'cartseesaw identify'): new sessions start on "
        "it, offered as the lab rig 'fitted'",
    )
    p.add_argument("--max-sessions", type=int, default=12, help="browser sessions at once")
    p.add_argument("--open", action="store_true", help="open the lab in the web browser")
    p.add_argument(
        "--classroom",
        action="store_true",
        help="a class on one server: students join with a class code (shown as a link and a QR "
        "code on the teacher's page, whose address is printed at start); required for any "
        "--host other than this machine",
    )
    p.add_argument(
        "--allow-host",
        action="append",
        default=[],
        metavar="NAME",
        help="another Host name the lab answers to (a DNS name of this machine); repeatable",
    )
    p.add_argument(
        "--sessions-per-student",
        type=int,
        default=2,
        help="classroom: tabs one join token may open",
    )
    p.add_argument(
        "--token-hours", type=float, default=8.0, help="classroom: how long a join token lasts [h]"
    )
    p.add_argument(
        "--experiment-slots",
        type=int,
        default=1,
        help="runs of the paper's experiments at once, all sessions together (others queue)",
    )
    p.add_argument(
        "--max-record-s", type=float, default=60.0, help="longest recording [s] (default 60)"
    )
    p.set_defaults(func=run)


def _own_address() -> str:
    """The machine's address on its network (its host name if it has none but loopback)."""
    import socket

    name = socket.gethostname()
    try:
        address = socket.gethostbyname(name)
    except OSError:
        return name
    return name if address.startswith("127.") else address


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

    from ..app.blas import limit_blas_threads
    from ..app.server import create_app

    limit_blas_threads(1)  # 4x4 matrices: BLAS threads only spin (see app/blas.py)
    from ..app.session import LabConfig, available_rigs

    rig = LAB_RIGS[args.rig]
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
    if args.host not in LOCAL_HOSTS and not args.classroom:
        raise field_error(
            "--host",
            args.host,
            "127.0.0.1 (this machine only), or --classroom for a room's network: the lab "
            "refuses to serve other machines without its join tokens",
        )
    for name, value, lo in (
        ("--sessions-per-student", args.sessions_per_student, 1),
        ("--experiment-slots", args.experiment_slots, 1),
    ):
        if value < lo:
            raise field_error(name, value, f"an integer >= {lo}")
    if not 0 < args.token_hours <= 24 * 7:
        raise field_error("--token-hours", args.token_hours, "hours in (0, 168]")
    if not 1 <= args.max_record_s <= 600:
        raise field_error("--max-record-s", args.max_record_s, "seconds in [1, 600]")
    check_listen(args.host, args.port)
    from ..app.access import Access, Classroom, allowed_hosts

    config = LabConfig(
        max_sessions=args.max_sessions, default_rig=rig, max_record_s=args.max_record_s
    )
    shown = args.host
    if args.host in ("0.0.0.0", "::"):
        # A wildcard bind: students need this machine's address, not loopback.
        shown = _own_address() if args.classroom else "127.0.0.1"
    url = f"http://{'[' + shown + ']' if ':' in shown else shown}:{args.port}/"
    classroom = None
    if args.classroom:
        classroom = Classroom(
            config.rate_limit_per_s,
            config.rate_burst,
            token_ttl=args.token_hours * 3600.0,
            sessions_per_token=args.sessions_per_student,
        )
    access = Access(
        hosts=allowed_hosts(args.host, args.allow_host),
        classroom=classroom,
        public_url=url,
        experiment_slots=args.experiment_slots,
    )
    print(f"cartseesaw lab: serving {url} (Ctrl+C stops)", flush=True)
    if classroom is not None:
        print(
            f"cartseesaw lab: classroom: students join at {url}?class={classroom.code}\n"
            f"cartseesaw lab: the teacher's page (keep this link private): "
            f"{url}teacher#key={classroom.teacher_key}",
            flush=True,
        )
    if args.open:
        import threading
        import webbrowser

        threading.Timer(1.0, webbrowser.open, args=(url,)).start()
    uvicorn.run(
        create_app(config, access),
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
