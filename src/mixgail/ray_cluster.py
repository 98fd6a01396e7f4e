"""Connecting to Ray: the one way sweeps (``mixgail experiment --backend ray``) and rollout
workers (``mixgail train --rollout-workers N --backend ray``) reach a cluster.

``connect(address)`` joins the cluster at ``address`` (``HOST:PORT`` of its head, as printed by
``ray start --head``), else the one ``RAY_ADDRESS`` names, else starts a Ray instance on this
machine. A Ray connection this process already holds (``ray.init`` called by the user) is used
as it is. Ray itself waits minutes (on this machine more than five) for a head that does not
answer, so an address is first probed, bounded by :data:`CONNECT_TIMEOUT_S`: a TCP connection,
then the HTTP/2 greeting that every gRPC server (a Ray head's GCS, a Ray client server) answers
with a SETTINGS frame. A wrong or dead address, or a port where something else listens, is a
one-line :class:`MixgailError` within seconds, never a hang.
"""

from __future__ import annotations

import os
import socket
import time
from types import ModuleType
from typing import Any

from mixgail.errors import MixgailError

CONNECT_TIMEOUT_S = 10.0
"""How long the TCP probe of a Ray address may take before the address counts as unreachable."""

# The client connection preface of HTTP/2 (RFC 9113, 3.4) and an empty SETTINGS frame; a
# server's first frame in return is its SETTINGS (type 4).
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
_HTTP2_SETTINGS = 4

INSTALL_HINT = "python3 -m pip install -c constraints.txt 'ray[default]'"


def import_ray() -> ModuleType:
    """The ``ray`` module, or a one-line MixgailError that says how to install it."""
    try:
        import ray
    except ImportError:
        raise MixgailError(f"the ray backend needs Ray: {INSTALL_HINT}") from None
    return ray


def _host_port(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a ``[ray://]HOST:PORT`` address; None for ``auto`` / ``local``."""
    if address in ("auto", "local"):
        return None
    bare = address.removeprefix("ray://")
    host, sep, port = bare.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise MixgailError(f"Ray address {address!r} is not HOST:PORT (e.g. 10.0.0.1:6379, as `ray start --head` prints)")
    return host.strip("[]"), int(port)


def probe(address: str, timeout: float | None = None) -> None:
    """Raise a one-line MixgailError unless a gRPC server answers at ``address`` within
    ``timeout`` seconds in all (default :data:`CONNECT_TIMEOUT_S`; ``auto`` and ``local`` are
    left to Ray, which answers those at once)."""
    target = _host_port(address)
    if target is None:
        return
    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    deadline = time.monotonic() + timeout  # one bound for the whole probe, not one per step
    try:
        with socket.create_connection(target, timeout=timeout) as sock:
            sock.settimeout(max(deadline - time.monotonic(), 1e-3))
            sock.sendall(_HTTP2_PREFACE)
            head = b""
            while len(head) < 9:  # a frame header: length (3), type (1), flags (1), stream (4)
                sock.settimeout(max(deadline - time.monotonic(), 1e-3))
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    break
                head += chunk
    except OSError as exc:
        reason = "timed out" if isinstance(exc, socket.timeout) else (exc.strerror or str(exc) or type(exc).__name__)
        raise MixgailError(
            f"cannot reach the Ray cluster at {address} ({reason} within {timeout:g} s); "
            "start it with `ray start --head` or check the address"
        ) from None
    if len(head) < 9 or head[3] != _HTTP2_SETTINGS:
        raise MixgailError(
            f"{address} does not answer as a Ray head (no gRPC there); give the address that "
            "`ray start --head` prints (HOST:6379 by default)"
        )


def connect(address: str | None = None, num_cpus: int | None = None) -> bool:
    """Connect this process to Ray (see the module docstring).

    Args:
        address: the cluster's ``HOST:PORT``; None or "" falls back to ``RAY_ADDRESS``, then
            to a new Ray instance on this machine.
        num_cpus: CPUs of that new local instance (default: Ray's, the machine's count).

    Returns:
        Whether this call connected: the caller then ends the connection (``ray.shutdown()``);
        False when the process was already connected.

    Raises:
        MixgailError: Ray is not installed, or the cluster cannot be reached (one line).
    """
    ray = import_ray()
    if ray.is_initialized():
        return False
    target = address or os.environ.get("RAY_ADDRESS") or ""
    if target:
        probe(target)
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
    if address:
        kwargs["address"] = address
    elif num_cpus and not target:
        kwargs["num_cpus"] = num_cpus
    try:
        ray.init(**kwargs)
    except (ConnectionError, TimeoutError, RuntimeError, ValueError) as exc:
        where = f" at {target}" if target else ""
        raise MixgailError(f"cannot connect to Ray{where}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
    return True
