"""Shared fixtures. Tests that need the real data in ../shared skip only when it is absent."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("EVOGRASP_SHARED", REPO.parent / "shared"))


def pytest_configure(config):
    # A cache private to the test session: tests never depend on (or pollute) the user's cache.
    if "EVOGRASP_CACHE" not in os.environ:
        os.environ["EVOGRASP_CACHE"] = tempfile.mkdtemp(prefix="evograsp-test-cache-")
    os.environ.setdefault("EVOGRASP_NO_PROGRESS", "1")


@pytest.fixture(scope="session")
def shared() -> Path:
    if not (SHARED / "data").is_dir():
        pytest.skip("../shared is absent")
    return SHARED


@pytest.fixture(scope="session")
def multidex_root(shared) -> Path:
    return shared / "data" / "MultiDex_UR"


@pytest.fixture(scope="session")
def dexgraspnet_root(shared) -> Path:
    return shared / "data" / "dexgraspnet_sample"


@pytest.fixture(scope="session")
def urdf_path(shared) -> Path:
    return shared / "assets" / "sr_grasp_description" / "urdf" / "shadowhand.urdf"


CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--ignore-gpu-blocklist"]


@pytest.fixture(scope="module")
def browser():
    """A headless Chromium (software WebGL) through Playwright; skips where either is missing."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed")
    if not Path(CHROMIUM).is_file() or shutil.which(CHROMIUM) is None:
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()
