"""Connecting to Dask distributed: a local cluster, or a running scheduler, plain or with TLS.

Drives are personal data (where a car went, and when), so a batch never sends them in clear over
the network: a scheduler address with plain TCP must be on this host (loopback or one of this
host's own addresses) unless the caller says ``insecure``. TLS uses dask's own security
configuration (:class:`distributed.Security`), from a CA file and this client's certificate
and key; the scheduler and workers are started with theirs (docs/fleet.md section 4).
"""

from __future__ import annotations

import ipaddress
import logging
import socket
from dataclasses import dataclass

from road_id.errors import UserError

CONNECT_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class TlsFiles:
    """PEM files: the CA that signed the cluster's certificates, this client's cert and key."""

    ca_file: str
    cert: str
    key: str


def security(tls: TlsFiles | None):
    """Return a :class:`distributed.Security` requiring encryption, or None without TLS files."""
    if tls is None:
        return None
    from distributed import Security

    for name, path in (("CA", tls.ca_file), ("certificate", tls.cert), ("key", tls.key)):
        try:
            with open(path, "rb"):
                pass
        except OSError as exc:
            raise UserError(f"cannot read the TLS {name} file {path}: {exc.strerror}") from None
    return Security(
        tls_ca_file=tls.ca_file,
        tls_client_cert=tls.cert,
        tls_client_key=tls.key,
        require_encryption=True,
    )


def _local_addresses() -> set[str]:
    names = {"localhost", socket.gethostname(), socket.getfqdn()}
    addresses = {"127.0.0.1", "::1"}
    for name in names:
        try:
            addresses.update(info[4][0] for info in socket.getaddrinfo(name, None))
        except OSError:
            pass
    try:
        import psutil

        for entries in psutil.net_if_addrs().values():
            addresses.update(e.address.split("%")[0] for e in entries)
    except ImportError:
        pass
    return addresses | names


def is_this_host(host: str) -> bool:
    """Whether ``host`` (a name or an IP address) is this machine."""
    try:
        if ipaddress.ip_address(host).is_loopback:
            return True
    except ValueError:
        pass
    return host in _local_addresses()


def check_address(address: str, tls: TlsFiles | None, insecure: bool) -> str:
    """Return the scheduler address, refused when data would leave this host in clear.

    See the module docstring.
    """
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        host, _ = parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise UserError(f"bad scheduler address {address!r}: {exc}") from None
    if scheme == "tls" and tls is None:
        raise UserError(
            f"{address} is a TLS scheduler: give --tls-ca-file, --tls-cert and --tls-key"
        )
    if scheme == "tcp" and tls is not None:
        raise UserError(f"TLS files were given but {address} is plain TCP; use tls://")
    if scheme not in ("tcp", "tls"):
        raise UserError(f"scheduler protocol {scheme!r} is not supported; use tcp:// or tls://")
    if scheme == "tcp" and not insecure and not is_this_host(host):
        raise UserError(
            f"refusing to send drives over plain TCP to {host}, which is not this "
            "host: use a TLS scheduler (tls:// with --tls-ca-file, --tls-cert, "
            "--tls-key) or accept it with --insecure"
        )
    return f"{scheme}://{location}"


def connect(
    scheduler: str | None,
    workers: int,
    tls: TlsFiles | None,
    insecure: bool,
    timeout_s: float = CONNECT_TIMEOUT_S,
):
    """Return a ``distributed.Client`` to ``scheduler``, else to a local cluster of ``workers``.

    UserError when the scheduler cannot be reached. The caller closes the client (and its
    cluster, ``client.cluster`` for a local one).
    """
    from distributed import Client, LocalCluster

    sec = security(tls)
    if scheduler is not None:
        address = check_address(scheduler, tls, insecure)
        try:
            return Client(address, security=sec, timeout=timeout_s, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UserError(
                f"cannot reach the Dask scheduler at {address}: "
                f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
            ) from None
    if workers < 1:
        raise UserError("--workers must be at least 1")
    kwargs = {"protocol": "tls://", "security": sec} if sec is not None else {}
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
        **kwargs,
    )
    return Client(cluster, security=sec, set_as_default=False)
