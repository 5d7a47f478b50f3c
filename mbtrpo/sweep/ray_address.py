"""The Ray address a sweep or a search joins, checked before any work: its form, and that
something answers there.

``ray.init`` takes a malformed address as a traceback, and waits for minutes (retrying) on
``HOST:PORT`` where no Ray head listens; both are refused here in one line instead, before the
store is opened.
"""

from __future__ import annotations

import os
import re

from mbtrpo.errors import printable
from mbtrpo.sweep.errors import SweepError
from mbtrpo.sweep.servers import connection_problem

AUTO = "auto"
"""Ray's address for the cluster already running on this machine (``ray start --head``)."""

_HOST_PORT = re.compile(r"^(?P<host>\[[0-9A-Fa-f:.]+\]|[^:/\s\[\]]+):(?P<port>[0-9]{1,5})$")


def address_in_use(address: str | None) -> tuple[str, str] | None:
    """The address a sweep joins and where it comes from (``--address`` or ``RAY_ADDRESS``),
    or None for a Ray of its own (an empty ``RAY_ADDRESS`` is unset, as Ray reads it)."""
    if address is not None:
        return address, "--address"
    from_environment = os.environ.get("RAY_ADDRESS")
    if from_environment:
        return from_environment, "RAY_ADDRESS"
    return None


def host_and_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of ``HOST:PORT`` or ``ray://HOST:PORT`` (a port in 1-65535), else None."""
    match = _HOST_PORT.match(address.removeprefix("ray://"))
    if match is None or not 1 <= int(match["port"]) <= 65535:
        return None
    return match["host"].strip("[]"), int(match["port"])


def check_address(address: str | None, reach: bool = True) -> None:
    """Refuse (:class:`SweepError`, one line) an address Ray cannot join: empty, not of the
    form ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``, or (``reach``) one where no server
    accepts a connection within :data:`~mbtrpo.sweep.servers.CONNECT_TIMEOUT_S`. ``auto`` is
    left to Ray, which answers at once when no cluster runs here."""
    found = address_in_use(address)
    if found is None:
        return
    value, source = found
    shown = f"{source} {printable(value)}" if value else f"{source}: an empty address"
    if not value.strip():
        raise SweepError(shown)
    if value == AUTO:
        return
    target = host_and_port(value)
    if target is None:
        raise SweepError(f"{shown}: not a Ray address (HOST:PORT, ray://HOST:PORT or auto)")
    if not reach:
        return
    problem = connection_problem(*target)
    if problem is not None:
        raise SweepError(f"{shown}: no Ray head answers there ({problem})")
