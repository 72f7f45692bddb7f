"""The viewer page: one self-contained HTML document (inline CSS and JS, no network) for three uses.

* ``static``: the scene is embedded (``evograsp view --html``, the demo report's grasp views);
* ``serve``: the same page served by ``evograsp view --serve``;
* ``app``: the labelling app (``evograsp label``) — the page fetches batches from the app's JSON API and
  adds preferred / not preferred / skip, progress and Evolve.
"""

from __future__ import annotations

import html
import json

from evograsp.view.webgl import RENDERER_JS

MODES = ("static", "serve", "app")

PAGE_CSS = r"""
* { box-sizing: border-box; }
html, body { margin: 0; height: 100%; font: 14px/1.4 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1d2430; }
body { display: grid; grid-template-rows: auto 1fr; grid-template-columns: 1fr 300px; height: 100vh; }
header { grid-column: 1 / 3; display: flex; gap: 16px; align-items: center; padding: 8px 14px; background: #243447; color: #fff; }
header h1 { font-size: 16px; margin: 0; font-weight: 600; }
header .spacer { flex: 1; }
header input { width: 150px; padding: 3px 6px; border-radius: 4px; border: 0; }
#progress { font-variant-numeric: tabular-nums; }
main { position: relative; min-height: 0; }
#view { width: 100%; height: 100%; display: block; touch-action: none; cursor: grab; }
#info { position: absolute; left: 12px; top: 10px; background: rgba(255,255,255,.9); padding: 6px 10px; border-radius: 6px; box-shadow: 0 1px 4px rgba(0,0,0,.15); }
#info .title { font-weight: 600; }
#help { position: absolute; left: 12px; bottom: 8px; color: #5b6676; font-size: 12px; }
aside { border-left: 1px solid #d6dbe3; padding: 10px; overflow-y: auto; display: flex; flex-direction: column; gap: 10px; background: #fafbfc; }
#grasps { display: grid; grid-template-columns: repeat(6, 1fr); gap: 4px; }
.chip { position: relative; height: 30px; border: 1px solid #b8c2d0; border-radius: 5px; background: #e8edf3; cursor: pointer; font-size: 12px; }
.chip.pref { background: #c8ebd5; border-color: #3cb36f; }
.chip.not { background: #f5cccb; border-color: #d9534f; }
.chip.tie { background: repeating-linear-gradient(45deg, #c8ebd5, #c8ebd5 4px, #f5cccb 4px, #f5cccb 8px); }
.chip.sel { outline: 2px solid #243447; outline-offset: 1px; }
.chip.mine::after { content: ""; position: absolute; right: 2px; top: 2px; width: 6px; height: 6px; border-radius: 3px; background: #243447; }
.row { display: flex; gap: 6px; flex-wrap: wrap; }
button.act { flex: 1; padding: 7px 8px; border-radius: 5px; border: 1px solid #9aa6b5; background: #fff; cursor: pointer; font-size: 13px; }
button.act:disabled { opacity: .45; cursor: default; }
#btn-pref { background: #3cb36f; color: #fff; border-color: #2e8f58; }
#btn-not { background: #d9534f; color: #fff; border-color: #b33d39; }
#btn-evolve { background: #243447; color: #fff; font-weight: 600; }
.badge { display: inline-block; padding: 0 6px; border-radius: 8px; font-size: 12px; margin-left: 6px; color: #fff; }
.badge.ok { background: #2e8f58; } .badge.fail { background: #b33d39; }
#status { min-height: 2.8em; color: #44505f; font-size: 13px; white-space: pre-wrap; }
#status.error { color: #b33d39; }
.app-only { display: none; }
body.app .app-only { display: flex; }
select { width: 100%; padding: 4px; }
"""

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
  <div class="row app-only"><button class="act" id="btn-skip">skip (space)</button><button class="act" id="btn-clear">clear</button></div>
  <div class="row app-only"><button class="act" id="btn-evolve">Evolve</button></div>
  <div id="status"></div>
</aside>
"""

PAGE_JS = r"""
(function () {
  "use strict";
  const cfg = JSON.parse(document.getElementById("evograsp-config").textContent);
  const $ = (id) => document.getElementById(id);
  const COLORS = { "1": [0.24, 0.70, 0.44], "-1": [0.85, 0.33, 0.31], "0": [0.55, 0.63, 0.74] };
  const POLL_MS = 1500;
  let viewer = null, payload = null, sceneIndex = 0, sel = 0, showAll = false;
  let state = null, seq = 0, appliedSeq = 0, busy = false, handLoaded = false;

  function status(msg, isError) {
    const s = $("status"); s.textContent = msg || ""; s.classList.toggle("error", !!isError);
    document.body.dataset.error = isError ? msg : "";
  }
  function scene() { return payload ? payload.scenes[sceneIndex] : null; }
  function count() { const s = scene(); return s ? s.grasps.length : 0; }
  // what the page knows of grasp i: resolved label, this labeller's own, verdicts
  function info(i) {
    const g = scene().grasps[i];
    if (cfg.mode !== "app" || !state) return { title: g.title, label: g.label || 0, mine: null, suc6: g.suc6, pen_mm: g.pen_mm };
    const s = state.grasps[i];
    return { title: g.title, label: s.label, mine: s.mine, suc6: s.suc6, pen_mm: s.pen_mm, plus: s.plus, minus: s.minus };
  }
  function renderList() {
    // chips are updated in place, never rebuilt: a poll's re-render must not swallow a click in progress
    const box = $("grasps");
    while (box.children.length > count()) box.lastChild.remove();
    while (box.children.length < count()) {
      const b = document.createElement("button");
      b.dataset.idx = box.children.length; b.textContent = String(box.children.length + 1);
      box.appendChild(b);
    }
    for (let i = 0; i < count(); i++) {
      const g = info(i), b = box.children[i];
      b.className = "chip" + (g.label > 0 ? " pref" : g.label < 0 ? " not" : (g.plus ? " tie" : "")) +
        (i === sel ? " sel" : "") + (g.mine ? " mine" : "");
      b.title = g.title;
    }
    viewer.setColors(Array.from({ length: count() }, (_, i) => COLORS[String(Math.sign(info(i).label || 0))]));
  }
  function renderInfo() {
    if (!count()) { $("grasp-title").textContent = "no grasps"; $("grasp-detail").textContent = ""; return; }
    const g = info(sel);
    $("grasp-title").textContent = g.title + "  (" + (sel + 1) + " of " + count() + ")";
    const d = $("grasp-detail"); d.textContent = "";
    const lab = document.createElement("span");
    lab.textContent = g.label > 0 ? "preferred" : g.label < 0 ? "not preferred" : "unlabelled";
    if (cfg.mode === "app" && state) lab.textContent += "  ·  votes +" + g.plus + " / −" + g.minus +
      (g.mine ? "  ·  you: " + (g.mine > 0 ? "preferred" : "not preferred") : "");
    d.appendChild(lab);
    if (g.suc6 !== null && g.suc6 !== undefined) {
      const b = document.createElement("span");
      b.className = "badge " + (g.suc6 ? "ok" : "fail"); b.id = "verdict";
      b.textContent = (g.suc6 ? "sim: holds" : "sim: drops") + (g.pen_mm !== null && g.pen_mm !== undefined ? " · pen " + g.pen_mm.toFixed(1) + " mm" : "");
      d.appendChild(b);
    }
  }
  function renderProgress() {
    if (cfg.mode !== "app" || !state) return;
    const n = state.grasps.filter((g) => g.plus + g.minus > 0).length;
    const mine = state.grasps.filter((g) => g.mine).length;
    $("progress").textContent = n + " of " + state.grasps.length + " labelled (you: " + mine + ") · batch " +
      state.batch.id + " · round " + state.batch.round;
    $("progress").dataset.labelled = n;
  }
  function render() { renderList(); renderInfo(); renderProgress(); }
  function select(i) {
    if (!count()) return;
    sel = (i + count()) % count(); viewer.select(sel); render();
  }
  function showScene(k) {
    sceneIndex = k; sel = 0; viewer.setScene(scene()); viewer.select(0);
    $("subtitle").textContent = scene().name + " · " + count() + " grasps";
    render();
  }
  function setBusy(on) {
    busy = on;
    for (const id of ["btn-pref", "btn-not", "btn-skip", "btn-clear", "btn-evolve"]) $(id).disabled = on;
  }

  // ---- labelling app ----
  let labelQueue = Promise.resolve();
  function labeller() { return $("labeller").value.trim(); }
  async function api(method, path, body) {
    const opts = { method: method, headers: {} };
    if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
    const r = await fetch(path, opts);
    let data = null;
    try { data = await r.json(); } catch (e) { data = { error: "bad response (HTTP " + r.status + ")" }; }
    if (!r.ok) throw new Error(data.error || "HTTP " + r.status);
    return data;
  }
  async function applyState(s, mySeq) {
    if (mySeq < appliedSeq) return;
    appliedSeq = mySeq;
    if (!state || s.batch.id !== state.batch.id) {
      const p = await api("GET", "/api/scene?batch=" + s.batch.id);
      if (!handLoaded) { viewer.setHand(p.hand); handLoaded = true; }
      const first = !state;
      payload = p; state = s; showScene(0);
      document.body.dataset.batch = s.batch.id;
      if (!first && !busy) status("new batch " + s.batch.id + " (round " + s.batch.round + ")");
    } else {
      state = s;
    }
    if (!busy) for (const id of ["btn-pref", "btn-not", "btn-skip", "btn-clear", "btn-evolve"]) $(id).disabled = !!s.busy;
    if (s.busy && !busy) status("another labeller started Evolve: wait for the next batch");
    render();
  }
  async function refresh() {
    const mySeq = ++seq;
    const s = await api("GET", "/api/state?labeller=" + encodeURIComponent(labeller()));
    await applyState(s, mySeq);
  }
  function nextUnlabelled(from) {
    for (let k = 1; k <= count(); k++) { const i = (from + k) % count(); if (!state.grasps[i].mine) return i; }
    return (from + 1) % count();
  }
  async function label(value) {
    if (!state || busy || state.busy || !count()) return;
    if (!labeller()) { status("type a labeller name first", true); return; }
    const i = sel, grasp = state.grasps[i].id, batch = state.batch.id;
    if (value !== 0) select(nextUnlabelled(i));
    const body = { batch: batch, grasp: grasp, label: value, labeller: labeller() };
    // one label request at a time, in click order: a later click on the same grasp must win
    labelQueue = labelQueue.then(async function () {
      const mySeq = ++seq;
      try {
        const s = await api("POST", "/api/label", body);
        await applyState(s, mySeq);
        status(value === 0 ? "cleared grasp " + (i + 1) : "grasp " + (i + 1) + ": " + (value > 0 ? "preferred" : "not preferred"));
      } catch (e) { status(e.message, true); }
    });
    return labelQueue;
  }
  async function evolve() {
    if (!state || busy) return;
    setBusy(true); status("evolving: one HPO round on this batch's labels, then a new batch …");
    try {
      const r = await api("POST", "/api/evolve", { batch: state.batch.id });
      setBusy(false);
      await refresh();
      status("round " + r.round + " learnt from batch " + r.learnt_batch + "; new batch " + r.batch);
    } catch (e) { setBusy(false); status(e.message, true); }
  }
  async function poll() {
    try { await refresh(); } catch (e) { status(e.message, true); }
    setTimeout(poll, POLL_MS);
  }
  function appStart() {
    document.body.classList.add("app");
    const saved = window.localStorage ? localStorage.getItem("evograsp.labeller") : null;
    $("labeller").value = saved || "labeller-" + Math.random().toString(16).slice(2, 6);
    $("labeller").addEventListener("change", function () {
      if (window.localStorage) localStorage.setItem("evograsp.labeller", labeller());
      refresh().catch((e) => status(e.message, true));
    });
    $("btn-pref").addEventListener("click", function () { label(1); });
    $("btn-not").addEventListener("click", function () { label(-1); });
    $("btn-clear").addEventListener("click", function () { label(0); });
    $("btn-skip").addEventListener("click", function () { select(sel + 1); });
    $("btn-evolve").addEventListener("click", evolve);
    poll();
  }

  function init() {
    $("title").textContent = cfg.title || "evograsp";
    document.body.dataset.mode = cfg.mode;
    try { viewer = new EvograspViewer($("view")); }
    catch (e) { status("cannot draw the scene: " + e.message, true); return; }
    window.evograsp = { viewer: viewer, selected: () => sel, state: () => state };
    $("grasps").addEventListener("click", function (e) {
      const b = e.target.closest(".chip");
      if (b) select(Number(b.dataset.idx));
    });
    $("btn-prev").addEventListener("click", function () { select(sel - 1); });
    $("btn-next").addEventListener("click", function () { select(sel + 1); });
    $("btn-all").addEventListener("click", function () {
      showAll = !showAll; viewer.setShowAll(showAll); $("btn-all").textContent = showAll ? "show one" : "show all";
    });
    document.addEventListener("keydown", function (e) {
      if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT") return;
      if (e.key === "ArrowLeft") select(sel - 1);
      else if (e.key === "ArrowRight") select(sel + 1);
      else if (cfg.mode === "app" && (e.key === "1" || e.key === "p")) label(1);
      else if (cfg.mode === "app" && (e.key === "2" || e.key === "n")) label(-1);
      else if (cfg.mode === "app" && e.key === " ") { e.preventDefault(); select(sel + 1); }
    });
    if (cfg.mode === "app") { appStart(); return; }
    payload = JSON.parse($("evograsp-scene").textContent);
    viewer.setHand(payload.hand);
    const pick = $("object");
    if (payload.scenes.length > 1) {
      pick.hidden = false;
      payload.scenes.forEach(function (s, k) { const o = document.createElement("option"); o.value = k; o.textContent = s.name; pick.appendChild(o); });
      pick.addEventListener("change", function () { showScene(Number(pick.value)); });
    }
    if (payload.scenes.length) showScene(0); else status("no scenes in this file", true);
  }
  init();
})();
"""


def _script_json(data) -> str:
    # "</" would end the script element early
    return json.dumps(data, separators=(",", ":")).replace("</", "<\\/")


def render_page(mode: str, title: str, payload: dict | None = None) -> str:
    """The page as one HTML string; ``payload`` (see :func:`~evograsp.view.scene.scene_payload`) is
    embedded in the static and serve modes and fetched from the API in the app mode."""
    if mode not in MODES:
        raise ValueError(f"page mode must be one of {MODES}")
    if (payload is None) != (mode == "app"):
        raise ValueError("the static and serve pages embed their scene; the app page fetches it")
    data = "" if payload is None else f'<script type="application/json" id="evograsp-scene">{_script_json(payload)}</script>\n'
    return (
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n"
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        '<link rel="icon" href="data:,">\n'
        f"<title>{html.escape(title)}</title>\n<style>{PAGE_CSS}</style></head>\n<body>{PAGE_BODY}"
        f'<script type="application/json" id="evograsp-config">{_script_json({"mode": mode, "title": title})}</script>\n'
        f"{data}<script>{RENDERER_JS}</script>\n<script>{PAGE_JS}</script>\n</body></html>\n"
    )
