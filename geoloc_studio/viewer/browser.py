"""Headless Chromium (Debian's ``/usr/bin/chromium``, driven by playwright) for screenshots of the viewer.

playwright never downloads a browser here: it is always given ``executable_path``. WebGL runs
in software (SwiftShader), so a machine without a GPU or display draws the same picture.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from geoloc_studio.errors import GeolocError

CHROMIUM_ARGS = [
    "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--disable-background-networking", "--disable-component-update", "--no-first-run", "--disable-sync",
]


def chromium_path() -> Path | None:
    """The Chromium binary: ``$GEOLOC_CHROMIUM``, else /usr/bin/chromium, else ``chromium`` on PATH."""
    for candidate in (os.environ.get("GEOLOC_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium")):
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return Path(candidate)
    return None


class Browser:
    """One headless Chromium page, as a context manager."""

    def __init__(self, size: tuple[int, int] = (1600, 1000)):
        self.size = size

    def __enter__(self) -> Browser:
        exe = chromium_path()
        if exe is None:
            raise GeolocError("headless screenshots need Chromium: install the Debian package 'chromium' "
                              "(apt-get install chromium) or set GEOLOC_CHROMIUM to a Chromium binary")
        try:
            from playwright.sync_api import sync_playwright
        except ImportError as exc:
            raise GeolocError(f"headless screenshots need the Python package playwright ({exc})") from None
        self._pw = sync_playwright().start()
        try:
            self._browser = self._pw.chromium.launch(executable_path=str(exe), args=CHROMIUM_ARGS, headless=True)
            self.page = self._browser.new_page(viewport={"width": self.size[0], "height": self.size[1]})
        except Exception:
            self._pw.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            self._browser.close()
        finally:
            self._pw.stop()

    def open(self, url: str, timeout_s: float = 60.0) -> None:
        self.page.goto(url, timeout=timeout_s * 1000, wait_until="load")

    def screenshot(self, timeout_s: float = 180.0) -> bytes:
        # software WebGL on a busy machine can take longer than playwright's 30 s default per frame
        return self.page.screenshot(type="png", timeout=timeout_s * 1000)


def is_blank(png: bytes, min_std: float = 4.0) -> bool:
    """True when a PNG is (nearly) one flat colour: nothing was drawn."""
    import io

    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.float32)
    return float(a.std(axis=(0, 1)).max()) < min_std
