"""The TCP sockets of another process (Linux, pidfd_getfd): to read or set TCP_NODELAY on a
server's end of a connection (tests/test_nodelay.py, benchmarks/kernel_echo.py)."""

from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import socket
import sys

SYS_PIDFD_GETFD = 438  # the same number on every Linux architecture
SUPPORTED = sys.platform.startswith("linux") and hasattr(os, "pidfd_open")


def _peer_port(s: socket.socket) -> int | None:
    try:
        return s.getpeername()[1]
    except OSError:  # a listening socket
        return None


@contextlib.contextmanager
def connected_sockets(pid: int, port: int):
    """Duplicates of the descriptors of process ``pid``'s connected IPv4 sockets bound to
    ``port``, as ``{peer port: socket}`` (closed after; an option set on one is set on the
    process's socket)."""
    libc = ctypes.CDLL(None, use_errno=True)
    pidfd = os.pidfd_open(pid)
    got: dict = {}
    try:
        for fd in os.listdir(f"/proc/{pid}/fd"):
            with contextlib.suppress(OSError):  # a descriptor closed meanwhile
                if not os.readlink(f"/proc/{pid}/fd/{fd}").startswith("socket:"):
                    continue
            dup = libc.syscall(SYS_PIDFD_GETFD, pidfd, int(fd), 0)
            if dup < 0:
                if ctypes.get_errno() == errno.EBADF:  # closed meanwhile
                    continue
                raise OSError(ctypes.get_errno(), f"pidfd_getfd of process {pid}'s descriptor {fd}")
            s = socket.socket(fileno=dup)
            if s.family == socket.AF_INET and s.getsockname()[1] == port and _peer_port(s) is not None:
                got[_peer_port(s)] = s
            else:
                s.close()
        yield got
    finally:
        for s in got.values():
            s.close()
        os.close(pidfd)


def set_nodelay(pid: int, port: int, value: bool) -> int:
    """Set TCP_NODELAY to ``value`` on every connected socket of process ``pid`` on ``port``;
    how many."""
    with connected_sockets(pid, port) as got:
        for s in got.values():
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, int(value))
        return len(got)
