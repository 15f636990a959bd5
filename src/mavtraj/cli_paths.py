"""Output paths of the CLI (plots, CSV, tlogs), checked before any work is done, so a typo
costs a one-line error instead of a flight's summary."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from mavtraj.errors import InvalidInputError

__all__ = ["PLOT_EXTENSIONS", "check_output_path"]

#: what matplotlib's Agg backend writes without extra packages
PLOT_EXTENSIONS = (".png", ".pdf", ".svg", ".jpg", ".jpeg", ".eps", ".ps", ".tif", ".tiff")


def check_output_path(flag: str, path: str, extensions: tuple[str, ...] | None = None) -> None:
    """Raise :class:`InvalidInputError` (naming ``flag`` and ``path``) unless ``path`` can be
    written: not a directory, an accepted extension, and creatable or appendable now (the
    check leaves an existing file untouched and removes a file it had to create)."""
    if not isinstance(path, str) or not path or "\x00" in path:
        raise InvalidInputError(f"{flag}: expected a file name, got {path!r}")
    p = Path(path)
    if p.is_dir():
        raise InvalidInputError(f"{flag} {path!r} is a directory, not a file")
    if extensions is not None and p.suffix.lower() not in extensions:
        raise InvalidInputError(
            f"{flag} {path!r}: unsupported extension {p.suffix or '(none)'!r} "
            f"(use one of {', '.join(extensions)})"
        )
    existed = p.exists()
    try:
        if existed:
            with open(p, "ab"):  # opens for writing, changes nothing
                pass
        else:
            with open(p, "xb"):
                pass
            with contextlib.suppress(OSError):
                os.unlink(p)
    except OSError as exc:
        raise InvalidInputError(f"{flag} {path!r}: cannot write: {exc.strerror or exc}") from None
