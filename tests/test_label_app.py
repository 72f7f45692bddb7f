"""The labelling app: its JSON API under bad requests and concurrent clicks, and end to end in Chromium."""

from __future__ import annotations

import io
import json
import sqlite3
import threading
import urllib.error
import urllib.request
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from evograsp.app import LabelSession, label_server
from evograsp.evolution import EvolveConfig
from evograsp.store import Store, schema
from tiny import tiny_model, write_meshes

NUM = 6


@pytest.fixture(scope="module")
def assets(tmp_path_factory):
    from evograsp.objects import load_object

    d = tmp_path_factory.mktemp("app")
    tiny_model("consistency").save_pretrained(d / "model")
    mesh = write_meshes(d / "meshes")[0]
    return SimpleNamespace(model=d / "model", mesh=mesh, obj=load_object(mesh))


@pytest.fixture
def app(assets, tmp_path):
    store = Store(tmp_path / "labels.sqlite")
    session = LabelSession(store, assets.obj, assets.model, EvolveConfig(steps=2, num=NUM), tmp_path / "run")
    server = label_server(session).start()
    yield SimpleNamespace(
        url=server.url, session=session, store=store, db=tmp_path / "labels.sqlite", run=tmp_path / "run"
    )
    server.stop()


def call(app, path: str, body=None, raw: bytes | None = None, content_type: str = "application/json"):
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    req = urllib.request.Request(
        app.url.rstrip("/") + path, data=data, headers={"Content-Type": content_type} if data is not None else {}
    )
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


def rows(db: Path) -> list[tuple]:
    """(batch, idx, labeller, value) of every label row, straight from SQLite."""
    con = sqlite3.connect(db)
    try:
        return sorted(
            con.execute(
                "SELECT g.batch_id, g.idx, l.labeller, l.value FROM labels l JOIN grasps g ON g.id = l.grasp_id"
            )
        )
    finally:
        con.close()


def test_bad_requests_get_clear_errors_and_leave_the_store_consistent(app):
    state = call(app, "/api/state?labeller=ann")[1]
    batch, grasps = state["batch"]["id"], [g["id"] for g in state["grasps"]]
    ok = {"batch": batch, "grasp": grasps[0], "label": 1, "labeller": "ann"}
    cases = [
        (dict(raw=b"{not json"), 400, "malformed JSON"),
        (dict(raw=b"[1, 2]"), 400, "must be an object"),
        (dict(raw=b"\xff\xfe"), 400, "malformed JSON"),
        (dict(body=ok, content_type="text/plain"), 415, "application/json"),
        (dict(body={k: v for k, v in ok.items() if k != "grasp"}), 400, "missing field 'grasp'"),
        (dict(body={**ok, "grasp": "abc"}), 400, "'grasp' must be an integer"),
        (dict(body={**ok, "grasp": True}), 400, "'grasp' must be an integer"),
        (dict(body={**ok, "label": 2}), 400, "label must be"),
        (dict(body={**ok, "label": "1"}), 400, "'label' must be an integer"),
        (dict(body={**ok, "labeller": ""}), 400, "labeller"),
        (dict(body={**ok, "labeller": 7}), 400, "'labeller' must be a string"),
        (dict(body={**ok, "grasp": 99999}), 404, "no grasp 99999"),
        (dict(body={**ok, "batch": 99999}), 404, "not in batch 99999"),
        (dict(raw=b'{"x": "' + b"a" * 70_000 + b'"}'), 413, "over 65536 bytes"),
    ]
    for kwargs, status, message in cases:
        got = call(app, "/api/label", **kwargs)
        assert got[0] == status and message in got[1]["error"], (kwargs.get("body"), got)
    assert call(app, "/api/scene?batch=abc") == (400, {"error": "field 'batch' must be an integer"})
    assert call(app, "/api/scene?batch=99999")[0] == 404
    assert call(app, "/nope")[0] == 404 and call(app, "/", body={})[0] == 405
    assert call(app, "/api/evolve", {"batch": batch + 1})[0] == 409
    status, err = call(app, "/api/evolve", {"batch": batch})
    assert status == 400 and "label some grasps first" in err["error"]
    assert app.store.batch(batch).status == "open" and app.store.counts()["labels"] == 0

    assert call(app, "/api/label", ok)[0] == 200
    assert call(app, "/api/label", {**ok, "grasp": grasps[1], "label": -1})[0] == 200
    status, evolved = call(app, "/api/evolve", {"batch": batch})
    assert status == 200 and evolved["round"] == 1 and evolved["batch"] == batch + 1
    assert call(app, "/api/evolve", {"batch": batch})[0] == 409
    late = call(app, "/api/label", {**ok, "grasp": grasps[2]})
    assert late[0] == 409 and "no more labels" in late[1]["error"]
    assert app.store.integrity_check() == "ok"
    assert app.store.counts() == {"objects": 1, "batches": 2, "grasps": 2 * NUM, "labels": 2, "rounds": 1}


def test_concurrent_identical_clicks_are_stored_exactly_once(app):
    state = call(app, "/api/state")[1]
    batch, grasps = state["batch"]["id"], [g["id"] for g in state["grasps"]]
    clicks = [(f"l{t % 3}", grasps[(t * 5 + k) % NUM], 1 if (t + k) % 2 else -1) for t in range(6) for k in range(NUM)]
    results = []

    def worker(t):
        for _ in range(3):  # a browser retrying the same click
            for who, g, v in clicks[t::6]:
                results.append(call(app, "/api/label", {"batch": batch, "grasp": g, "label": v, "labeller": who})[0])

    threads = [threading.Thread(target=worker, args=(t,)) for t in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results.count(200) == len(results) == 3 * len(clicks)
    stored = {(idx, who): v for _, idx, who, v in rows(app.db)}
    assert len(rows(app.db)) == len(stored) == len({(who, g) for who, g, _ in clicks})
    assert app.store.integrity_check() == "ok"


def test_the_command_starts_a_run_from_a_mesh_and_carries_on_from_its_store(assets, tmp_path):
    from evograsp.commands.label_cmd import build_session
    from evograsp.errors import InputError

    opts = dict(
        model=assets.model, num=4, steps=2, scale=1.0, seed=0, guided=True, beta=1.0, lr=1e-4, n_ft=1, sim=False
    )
    first = build_session(assets.mesh, None, tmp_path / "run", **opts)
    db = tmp_path / "run" / "labels.sqlite"
    assert first.store.path == db and first.batch_id == 1 and first.run_dir == (tmp_path / "run").resolve()
    again = build_session(None, db, None, **{**opts, "model": None})  # the store knows the object, model and run
    assert (again.batch_id, again.run_dir, again.base_path, again.obj.key) == (
        1,
        first.run_dir,
        first.base_path,
        assets.obj.key,
    )
    server = label_server(again)
    assert server.url.startswith("http://127.0.0.1:")  # this machine only, unless told otherwise
    server.httpd.server_close()
    Store(tmp_path / "empty.sqlite")
    with pytest.raises(InputError, match="holds no batch yet"):
        build_session(None, tmp_path / "empty.sqlite", None, **opts)
    with pytest.raises(InputError, match="--num"):
        build_session(assets.mesh, None, tmp_path / "run", **{**opts, "num": 1})


def test_a_store_from_a_newer_evograsp_is_refused_by_the_command(tmp_path, capsys):
    from evograsp.cli import main

    db = tmp_path / "labels.sqlite"
    Store(db)
    con = sqlite3.connect(db)
    con.execute("UPDATE schema_version SET version = 99")
    con.commit()
    con.close()
    assert main(["label", "--store", str(db)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "schema v99" in err and f"up to v{schema.latest_version()}" in err
    assert main(["label"]) == 2


# ---- in a real headless browser -------------------------------------------------------------------


def open_app(browser, url: str, labeller: str):
    ctx = browser.new_context(viewport={"width": 1000, "height": 640})
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("document.body.dataset.batch && window.evograsp.viewer.frames > 0", timeout=60_000)
    page.locator("#labeller").fill(labeller)
    page.locator("#labeller").press("Enter")
    page.locator("#labeller").blur()
    return ctx, page, errors


def wait_progress(page, text: str) -> None:
    page.wait_for_function(
        f"document.getElementById('progress').textContent.startsWith({json.dumps(text)})", timeout=30_000
    )


@pytest.mark.slow
def test_label_a_batch_in_the_browser_then_evolve_to_the_next(browser, app, tmp_path):
    from PIL import Image

    ctx, page, errors = open_app(browser, app.url, "ann")
    assert page.locator("#grasps .chip").count() == NUM and page.evaluate("document.body.dataset.batch") == "1"
    page.locator("#btn-pref").click()  # grasp 1
    page.locator("#btn-not").click()  # grasp 2
    page.locator("#btn-skip").click()  # grasp 3 left unlabelled
    page.keyboard.press("1")  # grasp 4, from the keyboard
    page.locator("#btn-not").click()  # grasp 5
    page.locator("#btn-pref").click()  # grasp 6
    wait_progress(page, f"5 of {NUM} labelled (you: 5)")
    assert rows(app.db) == [(1, 0, "ann", 1), (1, 1, "ann", -1), (1, 3, "ann", 1), (1, 4, "ann", -1), (1, 5, "ann", 1)]
    assert page.locator("#grasps .chip.pref").count() == 3 and page.locator("#grasps .chip.not").count() == 2

    shot = tmp_path / "app.png"
    page.screenshot(path=str(shot))
    px = np.asarray(Image.open(io.BytesIO(page.locator("#view").screenshot())).convert("RGB")).astype(int)
    assert px.std() > 20 and len(np.unique(px.reshape(-1, 3), axis=0)) > 100, "the 3D view is blank"

    page.locator("#btn-evolve").click()
    page.wait_for_function("document.body.dataset.batch === '2'", timeout=120_000)
    wait_progress(page, f"0 of {NUM} labelled")
    assert "round 1 learnt from batch 1" in page.locator("#status").inner_text()
    assert page.locator("#grasps .chip").count() == NUM and errors == []

    (r,) = app.store.rounds()
    assert (r["batch_id"], r["round"]) == (1, 1) and r["record"]["preferred"] == 3 and r["record"]["not_preferred"] == 2
    assert (app.run / "rounds" / "round_001" / "adapter" / "adapter_model.safetensors").is_file()
    b1, b2 = app.store.batches()
    assert (b1.status, b2.status, b2.adapter_round, b2.round) == ("used", "open", 1, 2)
    assert app.session.evolver.next_round == 2
    ctx.close()


@pytest.mark.slow
def test_two_browsers_label_the_same_batch_and_every_click_is_stored_once(browser, app):
    ctx_a, a, errors_a = open_app(browser, app.url, "ann")
    ctx_b, b, errors_b = open_app(browser, app.url, "bob")
    for _ in range(NUM):  # interleaved, without waiting for the answers
        a.locator("#btn-pref").click()
        b.locator("#btn-not").click()
    b.locator("#grasps .chip").nth(0).click()
    b.locator("#btn-pref").click()  # bob changes his mind on grasp 1
    for page in (a, b):
        wait_progress(page, f"{NUM} of {NUM} labelled (you: {NUM})")
    # the progress line is already complete after bob's first six clicks: wait for his seventh to be stored
    b.wait_for_function("window.evograsp.state().grasps[0].mine === 1", timeout=30_000)
    got = rows(app.db)
    assert len(got) == 2 * NUM
    assert got == sorted(
        [(1, i, "ann", 1) for i in range(NUM)] + [(1, 0, "bob", 1)] + [(1, i, "bob", -1) for i in range(1, NUM)]
    )
    a.wait_for_function("document.querySelectorAll('#grasps .chip.pref').length === 1", timeout=30_000)
    assert a.locator("#grasps .chip.tie").count() == NUM - 1  # one vote each way: a tie, not a label
    assert app.store.resolved_labels(1).tolist() == [1] + [0] * (NUM - 1)
    assert errors_a == errors_b == []
    ctx_a.close()
    ctx_b.close()


def test_sim_verdicts_show_as_badges(browser, app):
    app.store.set_verdicts(1, [True] + [False] * (NUM - 1), [0.5] * NUM)
    app.session._scenes.clear()
    ctx, page, _ = open_app(browser, app.url, "ann")
    page.wait_for_function("document.getElementById('verdict')", timeout=30_000)
    assert page.locator("#verdict").inner_text() == "sim: holds · pen 0.5 mm"
    page.locator("#btn-next").click()
    assert page.locator("#verdict").inner_text().startswith("sim: drops")
    ctx.close()


def test_on_a_table_the_app_draws_it_under_the_object(browser, assets, tmp_path):
    from evograsp.data.table import lowest_point

    cfg = EvolveConfig(steps=2, num=NUM, table=True)
    session = LabelSession(Store(tmp_path / "labels.sqlite"), assets.obj, assets.model, cfg, tmp_path / "run")
    assert session.table == pytest.approx(lowest_point(assets.obj))
    (scene,) = session.scene(session.batch_id)["scenes"]
    assert scene["table"]["height"] == pytest.approx(session.table) and scene["table"]["normal"] == [0.0, 0.0, 1.0]
    server = label_server(session).start()
    try:
        ctx, page, errors = open_app(browser, server.url, "ann")
        assert page.evaluate("window.evograsp.viewer.table !== null") and errors == []
        assert "on a table at z = " in page.locator("#subtitle").inner_text()
        ctx.close()
    finally:
        server.stop()
    # without one, the scene is as it always was
    plain = LabelSession(
        Store(tmp_path / "plain.sqlite"), assets.obj, assets.model, EvolveConfig(steps=2, num=NUM), tmp_path / "p"
    )
    assert plain.table is None and "table" not in plain.scene(plain.batch_id)["scenes"][0]
