"""Output paths checked at start-up, not after a long run."""
from __future__ import annotations

from pathlib import Path


def ensure_writable(p: Path, what: str, error: type[Exception] = ValueError) -> Path:
    """The directory of ``p`` exists or is created and the file can be written (it is left as found).

    Raises ``error`` with one line naming ``what`` and the path.
    """
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        existed = p.exists()
        with open(p, "ab"):
            pass
        if not existed:
            p.unlink()
    except OSError as exc:
        raise error(f"{what} {p}: cannot write there ({exc.strerror or exc})") from None
    return p
