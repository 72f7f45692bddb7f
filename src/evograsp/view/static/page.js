// The viewer page's controller (evograsp.view.page inlines it after renderer.js).
//
// It reads its mode from the #evograsp-config JSON: "static" and "serve" draw the scene embedded in
// #evograsp-scene; "app" (the labelling app) fetches batches from the app's JSON API
// (evograsp.app.server) and adds labelling, progress and Evolve. It must fetch nothing else and must
// not contain a closing script tag.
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
    const t = scene().table;
    $("subtitle").textContent = scene().name + " · " + count() + " grasps" +
      (t ? " · on a table at z = " + t.height.toFixed(3) + " m" : "");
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
