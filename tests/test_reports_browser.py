"""Open the built index.html in headless Chromium: images load, links resolve, page not blank.

Chromium is a system package (Debian ``chromium``). A missing browser FAILS this test with the
install command (CI must install it); set ``WEATHERFIT_SKIP_BROWSER=1`` to skip it explicitly on
a machine where it truly cannot be installed.
"""
from __future__ import annotations

import io
import os
from pathlib import Path
from urllib.parse import unquote, urlparse

import numpy as np
import pytest
from PIL import Image

from browser import INSTALL_HINT, Browser, find_chromium

# Headless Chromium on a local report: a hung browser fails in three minutes.
pytestmark = pytest.mark.timeout(180)

PAGE_PROBE = """
Promise.all(Array.from(document.images).map(img => img.complete ? null :
    new Promise(done => { img.onload = img.onerror = done; })))
.then(() => ({
  images: Array.from(document.images).map(i => ({src: i.getAttribute('src'), url: i.src,
      complete: i.complete, width: i.naturalWidth, height: i.naturalHeight})),
  links: Array.from(document.querySelectorAll('a[href]')).map(a => ({
      href: a.getAttribute('href'), url: a.href})),
  ids: Array.from(document.querySelectorAll('[id]')).map(e => e.id),
  stylesheets: Array.from(document.querySelectorAll('link[rel=stylesheet], script')).length,
  height: document.documentElement.scrollHeight,
  text: document.body.innerText.length,
}))
"""


@pytest.fixture(scope="module")
def chromium():
    exe = find_chromium()
    if exe is None:
        if os.environ.get("WEATHERFIT_SKIP_BROWSER") == "1":
            pytest.skip("WEATHERFIT_SKIP_BROWSER=1 and no Chromium: browser check skipped")
        pytest.fail(INSTALL_HINT, pytrace=False)
    return exe


@pytest.fixture(scope="module")
def page(chromium, full_report, tmp_path_factory):
    out = full_report.out_dir
    with Browser(chromium, width=1280, height=1800) as b:
        b.open(out / "index.html")
        probe = b.evaluate(PAGE_PROBE)
        shot = b.screenshot()
        full = b.screenshot(full_page=True)
        requests = b.requested_urls()
    shots = tmp_path_factory.mktemp("screenshots")
    (shots / "viewport.png").write_bytes(shot)
    (shots / "full.png").write_bytes(full)
    return {"probe": probe, "shot": shot, "full": full, "requests": requests, "out": out}


def test_every_image_loaded(page, full_report):
    images = page["probe"]["images"]
    expected = {b.png for b in full_report.document.blocks if hasattr(b, "png")}
    assert {i["src"] for i in images} == expected
    for img in images:
        assert img["complete"] and img["width"] > 0 and img["height"] > 0, img


def test_links_stay_inside_the_folder_and_resolve(page):
    out = page["out"].resolve()
    ids = set(page["probe"]["ids"])
    assert page["probe"]["links"], "the page has no links"
    for link in page["probe"]["links"]:
        href, url = link["href"], urlparse(link["url"])
        if href.startswith("#"):
            assert href[1:] in ids, f"broken anchor {href}"
            continue
        assert url.scheme == "file", f"link leaves the disk: {href}"
        target = Path(unquote(url.path)).resolve()
        assert target.is_relative_to(out), f"link outside the report folder: {href}"
        assert target.is_file(), f"broken link {href}"


def test_page_requests_only_files_inside_the_folder(page):
    out = page["out"].resolve()
    assert page["requests"], "no requests recorded"
    for u in page["requests"]:
        p = urlparse(u)
        assert p.scheme == "file", f"network request {u}"
        assert Path(unquote(p.path)).resolve().is_relative_to(out), u
    assert page["probe"]["stylesheets"] == 0  # no external CSS, no scripts


def _not_blank(png: bytes) -> None:
    im = Image.open(io.BytesIO(png)).convert("RGB")
    arr = np.asarray(im, dtype=np.int64)
    assert arr.shape[0] > 500 and arr.shape[1] > 500
    rgb = arr.reshape(-1, 3) @ np.array([1 << 16, 1 << 8, 1])
    assert len(np.unique(rgb)) > 100, "screenshot has (almost) one colour"
    assert arr.std() > 15
    # text and tables in the top area, not just a frame
    top = arr[: arr.shape[0] // 3]
    assert (top.sum(axis=2) < 200).mean() > 0.005, "no dark text near the top"


def test_screenshots_are_not_blank(page):
    _not_blank(page["shot"])
    _not_blank(page["full"])
    full = Image.open(io.BytesIO(page["full"]))
    assert full.size[1] == pytest.approx(page["probe"]["height"], rel=0.05)
    assert full.size[1] > 5000  # every section laid out, figures included
    assert page["probe"]["text"] > 3000
