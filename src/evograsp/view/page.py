"""The viewer page: one self-contained HTML document (inline CSS and JS, no network) for three uses.

* ``static``: the scene is embedded (``evograsp view --html``, the demo report's grasp views);
* ``serve``: the same page served by ``evograsp view --serve``;
* ``app``: the labelling app (``evograsp label``) — the page fetches batches from the app's JSON API and
  adds preferred / not preferred / skip, progress and Evolve.

The CSS and JS are package files in ``view/static/`` (``page.css``, ``renderer.js``, ``page.js``), inlined
here into every page.
"""

from __future__ import annotations

import html
from importlib import resources

from evograsp import jsonio

MODES = ("static", "serve", "app")


def _static(name: str) -> str:
    # The CSS and JS are package files (view/static/) so they can be read, linted and diffed as what
    # they are; the page still inlines them, so it opens offline and fetches nothing.
    return (resources.files(__package__) / "static" / name).read_text(encoding="utf-8")


PAGE_CSS = _static("page.css")
RENDERER_JS = _static("renderer.js")  # the WebGL renderer: EvograspViewer

PAGE_BODY = r"""
<header>
  <h1 id="title"></h1><span id="subtitle"></span><span class="spacer"></span>
  <span id="progress" class="app-only"></span>
  <label class="app-only" style="gap:6px;align-items:center">labeller <input id="labeller" maxlength="64"></label>
</header>
<main>
  <canvas id="view" aria-label="3D view of the object and a hand pose"></canvas>
  <div id="info"><div class="title" id="grasp-title"></div><div id="grasp-detail"></div></div>
  <div id="help">drag: rotate · shift/right-drag: pan · wheel: zoom · double-click: reset · ←/→: grasp</div>
</main>
<aside>
  <select id="object" hidden></select>
  <div id="grasps"></div>
  <div class="row"><button class="act" id="btn-prev">← prev</button><button class="act" id="btn-next">next →</button>
    <button class="act" id="btn-all">show all</button></div>
  <div class="row app-only"><button class="act" id="btn-pref">preferred (1)</button>
    <button class="act" id="btn-not">not preferred (2)</button></div>
  <div class="row app-only"><button class="act" id="btn-skip">skip (space)</button>
    <button class="act" id="btn-clear">clear</button></div>
  <div class="row app-only"><button class="act" id="btn-evolve">Evolve</button></div>
  <div id="status"></div>
</aside>
"""

PAGE_JS = _static("page.js")  # the page's controller: viewer, labelling app


def _script_json(data) -> str:
    # strict JSON (NaN and infinities as null: a browser's JSON.parse refuses them); "</" would end the
    # script element early
    return jsonio.dumps(data, separators=(",", ":")).replace("</", "<\\/")


def render_page(mode: str, title: str, payload: dict | None = None) -> str:
    """The page as one HTML string; ``payload`` (see :func:`~evograsp.view.scene.scene_payload`) is
    embedded in the static and serve modes and fetched from the API in the app mode."""
    if mode not in MODES:
        raise ValueError(f"page mode must be one of {MODES}")
    if (payload is None) != (mode == "app"):
        raise ValueError("the static and serve pages embed their scene; the app page fetches it")
    data = (
        ""
        if payload is None
        else f'<script type="application/json" id="evograsp-scene">{_script_json(payload)}</script>\n'
    )
    config = _script_json({"mode": mode, "title": title})
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<link rel="icon" href="data:,">\n'
        f"<title>{html.escape(title)}</title>\n<style>\n{PAGE_CSS}</style></head>\n<body>{PAGE_BODY}"
        f'<script type="application/json" id="evograsp-config">{config}</script>\n'
        f"{data}<script>\n{RENDERER_JS}</script>\n<script>\n{PAGE_JS}</script>\n</body></html>\n"
    )
