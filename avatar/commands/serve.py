"""avatar serve [ARCHIVE] [--host 127.0.0.1] [--port 8000]"""

from __future__ import annotations

import sys

from avatar.options import value
from engine import validate

PORT = validate.Bound("the port", 0, 65535, integer=True)
LOOPBACK = ("127.0.0.1", "localhost", "::1")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "serve", help="serve the archive on the web, read-only: a live index, a 3D player for every clip, downloads"
    )
    p.add_argument("archive", nargs="?", default="archive", help="the archive folder (default: ./archive)")
    p.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only; see ssh -L)"
    )
    p.add_argument("--port", type=value(PORT), default=8000, help="port (default 8000; 0: any free port)")
    p.add_argument("-v", "--verbose", action="store_true", help="log every request, not only refused ones")
    p.set_defaults(run=run)


def ssh_line(port: int, listen: str = "127.0.0.1", env=None) -> str:
    """The `ssh -L` command that brings this server (listening on `listen`) to another
    machine's browser."""
    import getpass
    import os
    import socket

    env = os.environ if env is None else env
    parts = env.get("SSH_CONNECTION", "").split()
    host = parts[2] if len(parts) == 4 else socket.gethostname()
    if ":" in host:
        host = f"[{host}]"
    target = "[::1]" if listen in ("::1", "::") else "127.0.0.1"
    return f"ssh -N -L {port}:{target}:{port} {getpass.getuser()}@{host}"


def run(args) -> int:
    from avatar.commands.archive import require_archive
    from engine.text import printable
    from web.server import ArchiveServer

    require_archive(args.archive)
    try:
        server = ArchiveServer(args.archive, args.host, args.port, verbose=args.verbose)
    except OSError as exc:
        if exc.errno == 98:  # EADDRINUSE
            raise OSError(
                exc.errno, f"port {args.port} on {args.host} is in use; pick another with --port N (0: any free port)"
            ) from None
        raise
    port = server.server_address[1]
    if args.host not in LOOPBACK:
        print(
            f"avatar serve: warning: --host {printable(args.host)} listens beyond this machine: anyone who can reach "
            f"it on port {port} can read the archive (leave --host out and use ssh -L instead)",
            file=sys.stderr,
        )
    print(f"serving {printable(args.archive)} at {server.url}", flush=True)
    print(f"  from another machine: {ssh_line(port, args.host)}  then open http://127.0.0.1:{port}/", flush=True)
    print("  read-only; Ctrl-C stops it", flush=True)
    try:
        server.serve_forever(poll_interval=0.25)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    print("avatar serve: stopped", file=sys.stderr)
    return 0
