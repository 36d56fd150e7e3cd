"""Scraping EPW weather files from public sites, politely and resumably.

The site configuration (:mod:`~weatherfit.scrape.sites`), a confined, rate-limited HTTP
session (:mod:`~weatherfit.scrape.session`) with a disk cache
(:mod:`~weatherfit.scrape.http_cache`), the site catalogues
(:mod:`~weatherfit.scrape.catalog`), the file fetcher (:mod:`~weatherfit.scrape.fetch`)
and the download run with its index (:mod:`~weatherfit.scrape.download`,
:mod:`~weatherfit.scrape.download_index`), the dataset builder's web source
(:mod:`~weatherfit.scrape.web_source`) and the ``catalog`` / ``scrape`` commands of
``python -m weatherfit`` (:mod:`~weatherfit.scrape.cli`).

The two entry points are ``weatherfit.catalog(...)`` and ``weatherfit.download(...)`` (the
functions :func:`weatherfit.scrape.catalog.catalog` and
:func:`weatherfit.scrape.download.download`).
"""
