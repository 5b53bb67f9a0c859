"""Browser tests: Debian's chromium, headless, driven by playwright (no browser download).

``DOMINO_BROWSER_TESTS=require`` (set by tools/test.sh for the main venv) turns a missing
playwright or chromium into a failure; elsewhere (the Blender 4.2 venv, a machine without the
browser) the tests are skipped with the reason. ``DOMINO_CHROMIUM`` overrides /usr/bin/chromium.
"""

import os
import pathlib
import shutil
import tempfile

import pytest

CHROMIUM = os.environ.get("DOMINO_CHROMIUM", "/usr/bin/chromium")
#: Without the background-networking flags Chromium's own connections are refused by a closed network.
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _unavailable(why: str):
    if os.environ.get("DOMINO_BROWSER_TESTS") == "require":
        pytest.fail(f"browser tests required but {why} (bash tools/setup_env.sh installs both)")
    pytest.skip(why)


@pytest.fixture(scope="session")
def browser_context():
    """A fresh Chromium profile (persistent context in a temporary user-data-dir)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed in this venv")
    if not (pathlib.Path(CHROMIUM).is_file() and os.access(CHROMIUM, os.X_OK)):
        _unavailable(f"{CHROMIUM} is missing (apt-get install chromium)")
    profile = tempfile.mkdtemp(prefix="domino_chromium_")
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile,
            executable_path=CHROMIUM,
            args=ARGS,
            headless=True,
            viewport={"width": 1400, "height": 900},
            offline=True,
        )
        try:
            yield ctx
        finally:
            ctx.close()
            shutil.rmtree(profile, ignore_errors=True)
