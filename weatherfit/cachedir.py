"""Where weatherfit keeps what it downloads (catalogues, EPW files, the download index)."""
from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that moves the whole weatherfit cache (beats XDG_CACHE_HOME).
CACHE_ENV = "WEATHERFIT_CACHE"


def default_cache_dir() -> Path:
    """The weatherfit cache folder.

    ``$WEATHERFIT_CACHE`` if set, else ``$XDG_CACHE_HOME/weatherfit``, else
    ``~/.cache/weatherfit`` (the XDG base-directory default).

    Returns
    -------
    Path (not created here).
    """
    explicit = os.environ.get(CACHE_ENV)
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    # The XDG spec says a relative XDG_CACHE_HOME is invalid and must be ignored.
    if xdg and os.path.isabs(xdg):
        return Path(xdg) / "weatherfit"
    return Path.home() / ".cache" / "weatherfit"


def resolve_cache_dir(cache: str | os.PathLike | None = None) -> Path:
    """``cache`` if given, else :func:`default_cache_dir`; created if missing.

    Parameters
    ----------
    cache : folder to use instead of the default.

    Returns
    -------
    Path of an existing folder.
    """
    path = Path(cache).expanduser() if cache is not None else default_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create the weatherfit cache folder {path} ({exc}); "
                      f"pass --cache DIR or set {CACHE_ENV} to a writable folder") from exc
    return path
