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


ANSWER_TIMEOUT_S = 5.0
"""How long an HTTP server may take to answer one request before it is called silent."""


def http_problem(url: str, timeout: float | None = None) -> str | None:
    """Why no HTTP server answers one GET of ``url`` within about ``timeout`` seconds, in
    words (``accepted the connection but did not answer within 5 s``, ``no server answers
    there ([Errno 111] Connection refused)``), or None once any answer comes, an error status
    included (a server is there; what it says is its client's business). The request runs in
    a thread waited on for ``timeout`` plus a second: a name lookup that hangs, or a server
    that sends its answer a byte at a time, cannot hold the command longer. ``timeout`` None:
    :data:`ANSWER_TIMEOUT_S` as it is when called (tests lower it)."""
    if timeout is None:
        timeout = ANSWER_TIMEOUT_S
    import threading
    import urllib.error
    import urllib.request

    outcome: list[str | None] = []

    def ask() -> None:
        try:
            with urllib.request.urlopen(url, timeout=timeout):
                outcome.append(None)
        except urllib.error.HTTPError:
            outcome.append(None)
        except urllib.error.URLError as error:
            reason = error.reason
            if isinstance(reason, TimeoutError):
                outcome.append(f"accepted the connection but did not answer within {timeout:g} s")
            else:
                outcome.append(f"no server answers there ({error_line(str(reason))})")
        except TimeoutError:
            outcome.append(f"accepted the connection but did not answer within {timeout:g} s")
        except Exception as error:  # http.client's, ssl's, a malformed URL: not an answer
            outcome.append(f"no HTTP answer ({error_line(error, typed=True)})")

    asking = threading.Thread(target=ask, daemon=True)
    asking.start()
    asking.join(timeout + 1.0)
    if not outcome:
        return f"did not answer within {timeout:g} s"
    return outcome[0]
