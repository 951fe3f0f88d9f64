"""What the format checks share: each export parses the bytes it wrote, read back from the
temporary file before it is renamed into place (:func:`explorer.io.atomic_write_bytes`), and
a check that fails raises ValueError, so that a truncated or garbled file never replaces a
good one."""

from __future__ import annotations

import functools
import struct


def expect(ok, what: str) -> None:
    """A ValueError saying ``what`` unless ``ok``."""
    if not ok:
        raise ValueError(what)


def parse_check(fn):
    """Make the check ``fn(data, ...)`` raise ValueError for any parse failure of ``data``
    (a missing key, a short buffer), as the writers expect of a check."""

    @functools.wraps(fn)
    def check(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (KeyError, IndexError, TypeError, AttributeError, StopIteration, struct.error) as e:
            raise ValueError(f"{type(e).__name__}: {e}") from e

    return check


def expect_count(found: int, n: int, what: str) -> None:
    """A ValueError unless ``found`` (the points the file holds) is ``n``."""
    expect(found == n, f"{what} holds {found} points, {n} were written")


def last_line(data: bytes) -> bytes:
    """The last line of a text ``data`` that ends with a newline (a ValueError otherwise)."""
    expect(data.endswith(b"\n"), "the text does not end with a newline (truncated)")
    return data[data.rfind(b"\n", 0, len(data) - 1) + 1 : -1]
