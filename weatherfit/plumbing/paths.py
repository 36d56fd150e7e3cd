"""Where weatherfit keeps and finds files: the cache, the committed data, local mirrors."""
from __future__ import annotations

import os
from pathlib import Path

#: Environment variable naming a local EPW mirror laid out as ``<STATE>/<stem>.epw[.gz]``.
MIRROR_ENV = "WEATHERFIT_MIRROR"
#: Environment variable overriding the cache folder.
CACHE_ENV = "WEATHERFIT_CACHE"

#: The repository root (where ``data/`` lives) for an editable/source install.
REPO_ROOT: Path = Path(__file__).resolve().parents[2]
#: Committed small data.
DATA_DIR: Path = REPO_ROOT / "data"


def cache_dir() -> Path:
    """The weatherfit cache folder (created on first use).

    ``$WEATHERFIT_CACHE``, else ``$XDG_CACHE_HOME/weatherfit``, else ``~/.cache/weatherfit``.
    """
    if os.environ.get(CACHE_ENV):
        path = Path(os.environ[CACHE_ENV]).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        path = Path(base).expanduser() / "weatherfit"
    path.mkdir(parents=True, exist_ok=True)
    return path


def shared_mirror() -> Path | None:
    """The offline TMY3 mirror beside the checkout (``../shared/weather/tmy3``), if present."""
    path = REPO_ROOT.parent / "shared" / "weather" / "tmy3"
    return path if path.is_dir() else None


def local_mirror() -> Path | None:
    """The local mirror to use by default: ``$WEATHERFIT_MIRROR`` if set, else the shared one."""
    env = os.environ.get(MIRROR_ENV)
    if env:
        path = Path(env).expanduser()
        if not path.is_dir():
            raise FileNotFoundError(f"${MIRROR_ENV}={env} is not a directory; point it at a folder of EPW files")
        return path
    return shared_mirror()


def resolve_cache(cache: str | os.PathLike | None = None) -> Path:
    """``cache`` if given (created if missing), else :func:`cache_dir`."""
    if cache is None:
        return cache_dir()
    path = Path(cache).expanduser()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create the cache folder {path} ({exc}); pass a writable --cache DIR") from exc
    return path
