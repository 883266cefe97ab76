"""pymavlink-style connection strings: ``SCHEME:HOST:PORT``.

=========  ==========================================================
``udpin``  bind HOST:PORT, answer whoever sends to it
``udp``    same as ``udpin`` (as in pymavlink)
``udpout`` send to HOST:PORT from an ephemeral port
``tcp``    connect to a server at HOST:PORT (ArduPilot SITL: 5760)
``tcpin``  listen on HOST:PORT for any number of clients
=========  ==========================================================

IPv6 hosts are written in brackets: ``udpin:[::1]:14550``. Port 0 (let the OS choose) is
accepted only by the listening schemes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Scheme = Literal["udpin", "udpout", "tcp", "tcpin"]

_SCHEMES: dict[str, Scheme] = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "tcp": "tcp",
    "tcpin": "tcpin",
}
_LISTENING: frozenset[str] = frozenset({"udpin", "tcpin"})


@dataclass(frozen=True)
class ConnectionSpec:
    """A parsed connection string; ``scheme`` is normalised (``udp`` becomes ``udpin``)."""

    scheme: Scheme
    host: str
    port: int

    @property
    def is_listening(self) -> bool:
        """True for the schemes that bind HOST:PORT and wait for peers."""
        return self.scheme in _LISTENING

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme}:{host}:{self.port}"


def parse_connection(url: str) -> ConnectionSpec:
    """Parse ``SCHEME:HOST:PORT`` into a :class:`ConnectionSpec`.

    Raises ValueError naming the string and what is wrong with it.
    """
    scheme_text, sep, address = url.strip().partition(":")
    scheme = _SCHEMES.get(scheme_text.lower())
    if not sep or scheme is None:
        raise ValueError(
            f"connection string {url!r}: unknown scheme {scheme_text!r}; "
            f"expected one of {', '.join(sorted(_SCHEMES))} followed by :HOST:PORT"
        )
    host, sep, port_text = address.rpartition(":")
    if not sep:
        raise ValueError(f"connection string {url!r}: missing port (expected {scheme_text}:HOST:PORT)")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not host:
        raise ValueError(f"connection string {url!r}: missing host (expected {scheme_text}:HOST:PORT)")
    if not (port_text.isascii() and port_text.isdigit()):
        raise ValueError(f"connection string {url!r}: port {port_text!r} is not a decimal integer")
    port = int(port_text)
    lowest = 0 if scheme in _LISTENING else 1
    if not lowest <= port <= 65535:
        raise ValueError(f"connection string {url!r}: port {port} is outside {lowest}..65535")
    return ConnectionSpec(scheme=scheme, host=host, port=port)
