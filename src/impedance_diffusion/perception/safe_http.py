"""One HTTP(S) POST with the guarantees a client that carries a credential needs.

:func:`post_bytes` sends one request with ``http.client`` (nothing follows a redirect behind its back) and:

* refuses every redirect (3xx) with a one-line error naming the status and the target's origin only
  (``scheme://host:port``, never the path or query, which may carry a token);
* refuses to send a secret over plain ``http://`` to anything but loopback (``127.0.0.0/8``, ``::1``,
  ``localhost``) before any connection is made;
* holds a total deadline per request: the socket timeout of every step is the time left, and a watchdog
  shuts the socket down when the deadline passes, so a server dripping bytes cannot hold the call open;
* reads the reply in chunks up to a size limit (a larger ``Content-Length`` is refused unread);
* never prints what the server sent on an error: the message gives the status code, its standard reason
  phrase and the announced body length. The secret is redacted from every message it builds.

Environment proxies (``HTTP(S)_PROXY``) are not used: the connection goes straight to the named host.
"""

from __future__ import annotations

import contextlib
import http.client
import ipaddress
import re
import socket
import ssl
import threading
import time
from http import HTTPStatus
from urllib.parse import urljoin, urlsplit

from impedance_diffusion.errors import ImpedanceDiffusionError

CHUNK_BYTES = 65_536
"""Largest read per socket call while the reply body is read."""
MAX_ORIGIN_CHARS = 80
"""Longest origin printed in a message (a longer one is cut and ends in ``...``)."""

_PRINTABLE_URL_RE = re.compile(r"^[\x21-\x7e]+$")
_HEADER_VALUE_RE = re.compile(r"^[\x20-\x7e]*$")


def is_loopback_host(host: str | None) -> bool:
    """Whether ``host`` is ``localhost`` or a loopback IP literal (``127.0.0.0/8``, ``::1``); no DNS lookup."""
    if not host:
        return False
    host = host.strip("[]").rstrip(".").lower()
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def redact(text: str, secret: str | None) -> str:
    """``text`` with every occurrence of ``secret`` replaced by ``***``."""
    return text.replace(secret, "***") if secret else text


def origin_of(url: str, secret: str | None = None) -> str:
    """``scheme://host[:port]`` of ``url`` (no user info, path or query), printable, redacted and cut short."""
    try:
        parts = urlsplit(url)
        host = parts.hostname or "?"
        port = parts.port
    except ValueError:
        return "<an unparsable URL>"
    host = re.sub(r"[^\x21-\x7e]", "?", host)
    text = redact(f"{parts.scheme or '?'}://{host}" + (f":{port}" if port is not None else ""), secret)
    return text if len(text) <= MAX_ORIGIN_CHARS else text[: MAX_ORIGIN_CHARS - 3] + "..."


def describe_endpoint(url: str) -> str:
    """Origin and path of ``url``, without user info or query (for messages and logs)."""
    try:
        path = urlsplit(url).path
    except ValueError:
        path = ""
    return origin_of(url) + re.sub(r"[^\x21-\x7e]", "?", path)[:120]


def _status_text(code: int) -> str:
    try:
        return f"{code} {HTTPStatus(code).phrase}"
    except ValueError:
        return str(code)


def _reason(exc: BaseException) -> str:
    """A short, server-independent reason for a socket-level failure."""
    if isinstance(exc, socket.gaierror):
        return "the host name does not resolve"
    if isinstance(exc, ssl.SSLCertVerificationError):
        return "its TLS certificate does not verify"
    if isinstance(exc, ssl.SSLError):
        return f"TLS error ({getattr(exc, 'reason', None) or type(exc).__name__})"
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror.lower()
    return type(exc).__name__


class _Watchdog:
    """Shuts a socket down when the deadline passes (unblocks any read or write in progress)."""

    def __init__(self, sock: socket.socket, delay_s: float) -> None:
        self.fired = threading.Event()
        self._sock = sock
        self._timer = threading.Timer(max(delay_s, 0.0), self._fire)
        self._timer.daemon = True
        self._timer.start()

    def _fire(self) -> None:
        self.fired.set()
        # the plain socket's shutdown, also under TLS: the SSL wrapper's would unwrap it mid-read
        with contextlib.suppress(OSError):
            socket.socket.shutdown(self._sock, socket.SHUT_RDWR)

    def cancel(self) -> None:
        self._timer.cancel()


def post_bytes(
    url: str,
    body: bytes,
    headers: dict[str, str],
    *,
    timeout_s: float,
    max_response_bytes: int,
    secret: str | None = None,
    what: str = "endpoint",
) -> bytes:
    """POST ``body`` to ``url`` and return the reply body of a 2xx answer.

    Args:
        url: ``http://`` or ``https://`` URL (no user info).
        body: the request body.
        headers: request headers (may carry ``secret``, e.g. in ``Authorization``).
        timeout_s: total deadline of the request (connect, send, headers, body), seconds.
        max_response_bytes: longest accepted reply body, bytes.
        secret: a credential among ``headers``: plain ``http://`` to a non-loopback host is refused, and it is
            redacted from every message.
        what: how messages name the server (e.g. ``"VLM endpoint"``).

    Returns:
        The reply body (at most ``max_response_bytes`` bytes).

    Raises:
        ImpedanceDiffusionError: bad URL, credential over plain http, unreachable server, redirect, non-2xx
            status, deadline passed, oversized or truncated reply (one line, never the server's words).
    """
    where = redact(f"{what} {describe_endpoint(url)}", secret)
    if not isinstance(url, str) or not _PRINTABLE_URL_RE.match(url):
        raise ImpedanceDiffusionError(f"{what}: the URL must be printable ASCII without spaces")
    try:
        parts = urlsplit(url)
        host, port = parts.hostname, parts.port
    except ValueError:
        raise ImpedanceDiffusionError(f"{where}: the URL has an invalid host or port") from None
    if parts.scheme not in ("http", "https") or not host:
        raise ImpedanceDiffusionError(f"{where}: only http:// and https:// URLs with a host are supported")
    if parts.username is not None or parts.password is not None:
        raise ImpedanceDiffusionError(f"{what}: the URL must not carry user info (user:password@)")
    if secret and parts.scheme == "http" and not is_loopback_host(host):
        raise ImpedanceDiffusionError(
            f"{where}: refusing to send the API key over plain http:// to a non-loopback host; "
            "use https:// (plain http is allowed to 127.0.0.1, ::1 and localhost only)"
        )
    for name, value in headers.items():
        if not _HEADER_VALUE_RE.match(value):
            raise ImpedanceDiffusionError(f"{what}: header {name} holds characters HTTP does not allow")
    path = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
    deadline = time.monotonic() + timeout_s
    timeout_message = f"{where} did not answer within {timeout_s:g} s"
    if parts.scheme == "https":
        conn: http.client.HTTPConnection = http.client.HTTPSConnection(
            host, port, timeout=timeout_s, context=ssl.create_default_context()
        )
    else:
        conn = http.client.HTTPConnection(host, port, timeout=timeout_s)
    try:
        try:
            conn.connect()
        except TimeoutError:
            raise ImpedanceDiffusionError(timeout_message) from None
        except OSError as exc:
            raise ImpedanceDiffusionError(f"cannot reach {where}: {_reason(exc)}") from None
        sock = conn.sock
        watchdog = _Watchdog(sock, deadline - time.monotonic())
        try:
            return _exchange(
                conn, sock, url, path, body, headers, deadline, max_response_bytes, where, secret
            )
        except (OSError, ValueError, http.client.HTTPException) as exc:
            if watchdog.fired.is_set() or isinstance(exc, TimeoutError) or time.monotonic() >= deadline:
                raise ImpedanceDiffusionError(timeout_message) from None
            if isinstance(exc, http.client.HTTPException):
                raise ImpedanceDiffusionError(
                    f"{where} sent a malformed or truncated HTTP reply ({type(exc).__name__})"
                ) from None
            raise ImpedanceDiffusionError(f"{where} failed: {_reason(exc)}") from None
        finally:
            watchdog.cancel()
    finally:
        conn.close()


def _exchange(
    conn: http.client.HTTPConnection,
    sock: socket.socket,
    url: str,
    path: str,
    body: bytes,
    headers: dict[str, str],
    deadline: float,
    max_bytes: int,
    where: str,
    secret: str | None,
) -> bytes:
    def time_left() -> float:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        return left

    time_left()
    conn.request("POST", path, body=body, headers={**headers, "Connection": "close"})
    time_left()
    response = conn.getresponse()
    code = response.status
    length_text = response.getheader("Content-Length")
    length = int(length_text) if length_text and length_text.strip().isdigit() else None
    if 300 <= code < 400:
        location = response.getheader("Location")
        try:
            target = origin_of(urljoin(url, location), secret) if location else ""
        except ValueError:
            target = "<an unparsable Location>"
        raise ImpedanceDiffusionError(
            f"{where} answered HTTP {_status_text(code)}, a redirect"
            + (f" to {target}" if target else "")
            + "; redirects are not followed: set base_url to the final address"
        )
    if not 200 <= code < 300:
        size = f" ({length} bytes of body not shown)" if length is not None else " (body not shown)"
        raise ImpedanceDiffusionError(f"{where} answered HTTP {_status_text(code)}{size}")
    if length is not None and length > max_bytes:
        raise ImpedanceDiffusionError(
            f"{where} announced {length} bytes, more than max_response_bytes={max_bytes}"
        )
    chunks: list[bytes] = []
    total = 0
    while True:
        time_left()
        chunk = response.read1(min(CHUNK_BYTES, max_bytes + 1 - total))
        if not chunk:
            break
        chunks.append(chunk)
        total += len(chunk)
        if total > max_bytes:
            raise ImpedanceDiffusionError(f"{where} sent more than max_response_bytes={max_bytes}")
    if length is not None and total < length:
        if time.monotonic() >= deadline:
            raise TimeoutError  # the watchdog shut the socket at the deadline
        raise ImpedanceDiffusionError(f"{where} closed the connection after {total} of {length} bytes")
    return b"".join(chunks)
