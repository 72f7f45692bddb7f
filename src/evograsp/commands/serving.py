"""What the serving commands (``view --serve``, ``label``) check before they write anything."""

from __future__ import annotations

import socket

from evograsp.errors import InputError

#: ``--port``'s range (0: any free port)
PORTS = (0, 65535)


def check_address(host: str, port: int) -> None:
    """Refuse an address the server could not listen on (an unknown host, a port in use), with one
    line, before a store or a page is written; the server binds it again right after."""
    if port == 0:
        return  # any free port: nothing to take
    try:
        family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
        with socket.socket(family, socket.SOCK_STREAM) as probe:
            # as http.server does, so that a port in TIME_WAIT is not reported as in use
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((host, port))
    except OSError as e:
        raise InputError(f"cannot serve on {host}:{port}: {e.strerror or e}") from None
