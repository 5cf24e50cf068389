"""Open a rendered map in headless Chromium with the network off: the DOM after it ran, errors, a screenshot.

The tests and the benchmark use this to prove that the page works offline: every request
leaves through a proxy that does not exist and every host name fails to resolve, so anything
the page tried to fetch shows up as an error (the page records script and resource errors in
``data-mp-error-text``; Chromium logs console messages to stderr).
"""

from __future__ import annotations

import html
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

CHROMIUM = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
OFFLINE = (
    "--headless",
    "--no-sandbox",  # root in containers and CI
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--proxy-server=127.0.0.1:9",  # the discard port: nothing listens, every request fails
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--enable-logging=stderr",
    "--v=0",
)


def find_chromium() -> str | None:
    """The browser to use: $MISSIONPLAN_CHROMIUM, else the first Chromium on the PATH."""
    given = os.environ.get("MISSIONPLAN_CHROMIUM")
    if given:
        return given if shutil.which(given) else None
    return next((found for name in CHROMIUM if (found := shutil.which(name))), None)


@dataclass(frozen=True)
class PageRun:
    dom: str  # the document after the scripts ran (--dump-dom)
    log: str  # Chromium's stderr
    seconds: float  # wall time of the whole browser run, start-up included
    returncode: int

    def attribute(self, name: str) -> str | None:
        """An attribute of the <html> element, e.g. data-mp-ready."""
        m = re.search(r"<html\b[^>]*\s" + re.escape(name) + r'="([^"]*)"', self.dom)
        return html.unescape(m.group(1)) if m else None

    @property
    def ready(self) -> bool:
        return self.attribute("data-mp-ready") == "1"

    @property
    def console(self) -> list[str]:
        """Console messages from the page (it writes none of its own: any is a problem)."""
        return [line for line in self.log.splitlines() if ":CONSOLE" in line]

    @property
    def errors(self) -> list[str]:
        """Script and resource errors the page recorded, then console messages."""
        text = self.attribute("data-mp-error-text")
        return ([e for e in text.split(" | ") if e] if text else []) + self.console

    def count(self, css_class: str) -> int:
        """How many elements carry this class (Leaflet puts a layer's className on its SVG path)."""
        return len(re.findall(r'class="[^"]*(?<![\w-])' + re.escape(css_class) + r'(?![\w-])[^"]*"', self.dom))


def open_offline(
    page: str | os.PathLike[str],
    *,
    screenshot: str | os.PathLike[str] | None = None,
    window: tuple[int, int] = (1280, 900),
    budget_ms: int = 4000,
    timeout: float = 90.0,
    chromium: str | None = None,
) -> PageRun:
    """Load the page from disk with no network and return what it became."""
    browser = chromium or find_chromium()
    if browser is None:
        raise FileNotFoundError("no Chromium found (apt-get install chromium, or set MISSIONPLAN_CHROMIUM)")
    with tempfile.TemporaryDirectory(prefix="missionplan-chromium-") as profile:
        args = [browser, *OFFLINE, f"--user-data-dir={profile}", f"--window-size={window[0]},{window[1]}"]
        args += [f"--virtual-time-budget={budget_ms}", "--dump-dom"]
        if screenshot is not None:
            args.append(f"--screenshot={Path(screenshot).resolve()}")
        args.append(Path(page).resolve().as_uri())
        t0 = time.perf_counter()
        done = subprocess.run(args, capture_output=True, text=True, timeout=timeout, cwd=profile)
        seconds = time.perf_counter() - t0
    return PageRun(dom=done.stdout, log=done.stderr, seconds=seconds, returncode=done.returncode)
