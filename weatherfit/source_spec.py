"""A ``--source`` value turned into an EPW source: a folder, the packaged files or a website.

It sits above both kinds of source: :mod:`weatherfit.sources` (the contract and the local
ones) and :mod:`weatherfit.scrape.web_source` (a website, which implements that contract).
"""
from __future__ import annotations

from pathlib import Path

from weatherfit.sources import EPWSource, LocalSource, PackagedSource


def resolve_source(spec: str | Path | EPWSource | None) -> EPWSource:
    """Turn a ``--source`` value into a source.

    Parameters
    ----------
    spec : ``None`` (the local mirror: ``$WEATHERFIT_MIRROR`` or ``../shared/weather/tmy3``,
        else the packaged files), ``"packaged"``, ``"energyplus"``, ``"onebuilding"``, or a folder.
    """
    from weatherfit.plumbing.paths import local_mirror

    if isinstance(spec, EPWSource):
        return spec
    if spec is None:
        mirror = local_mirror()
        return LocalSource(mirror) if mirror is not None else PackagedSource()
    text = str(spec)
    if text == "packaged":
        return PackagedSource()
    if text in ("energyplus", "onebuilding"):
        from weatherfit.scrape.web_source import WebSource

        return WebSource(site=text)
    path = Path(text).expanduser()
    if not path.is_dir():
        raise FileNotFoundError(
            f"--source {text!r}: not a folder of EPW files, nor one of 'packaged', 'energyplus', 'onebuilding'")
    return LocalSource(path)
