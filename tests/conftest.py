"""Shared fixtures. Tests that need the real data carry the ``shared`` marker (declared in pyproject.toml)
and reach it only through the fixtures below; they skip, saying why, where it is absent. A test that asks
for one of those fixtures without the marker is an error at collection, so none skips unannounced."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
#: the real data: $EVOGRASP_SHARED, else (a fallback for a checkout beside it) the folder ``shared``
#: next to the repository
SHARED = Path(os.environ.get("EVOGRASP_SHARED", REPO.parent / "shared"))
#: the fixtures that reach the real data: a test using any of them (directly or through another
#: fixture) must carry ``@pytest.mark.shared``
SHARED_FIXTURES = frozenset({"shared", "multidex_root", "dexgraspnet_root", "urdf_path"})


def pytest_configure(config):
    # A cache private to the test session: tests never depend on (or pollute) the user's cache.
    if "EVOGRASP_CACHE" not in os.environ:
        os.environ["EVOGRASP_CACHE"] = tempfile.mkdtemp(prefix="evograsp-test-cache-")
    os.environ.setdefault("EVOGRASP_NO_PROGRESS", "1")


def unmarked_shared_tests(items) -> list[str]:
    """The ids of the collected tests that reach the real data without the ``shared`` marker."""
    return [
        item.nodeid
        for item in items
        if SHARED_FIXTURES & set(getattr(item, "fixturenames", ())) and item.get_closest_marker("shared") is None
    ]


def pytest_collection_modifyitems(config, items):
    unmarked = unmarked_shared_tests(items)
    if unmarked:
        raise pytest.UsageError("tests that need the real data without @pytest.mark.shared: " + ", ".join(unmarked))


@pytest.fixture(scope="session")
def shared() -> Path:
    if not (SHARED / "data").is_dir():
        pytest.skip(f"the real data is absent: no {SHARED / 'data'} (set EVOGRASP_SHARED)")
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
