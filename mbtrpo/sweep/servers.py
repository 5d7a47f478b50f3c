"""Whether a server answers at an address, asked before any work: a client library (Ray,
MLflow) pointed at a port where nothing listens retries for minutes before it says so."""

from __future__ import annotations

import socket

from mbtrpo.errors import error_line

CONNECT_TIMEOUT_S = 5.0
"""How long a server's port may take to accept a connection before it is called silent."""


def connection_problem(host: str, port: int) -> str | None:
    """Why no connection to ``host:port`` opens within :data:`CONNECT_TIMEOUT_S` (the error in
    one line: ``[Errno 111] Connection refused``, ``timed out``), or None when one opens."""
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S):
            return None
    except OSError as error:
        return error_line(error) or "timed out"
