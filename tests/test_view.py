"""3D views: the hand geometry matches MuJoCo, GLB and HTML files, the view command, the page offline."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import tomllib
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh

from evograsp.data import GraspSet
from evograsp.errors import InputError
from evograsp.hand.assets import canonical_hand_xml
from evograsp.objects.mesh import load_mesh
from evograsp.pose import matrix_to_quat, rot6d_to_matrix
from evograsp.view import build_glb_scene, grasp_scene, hand_parts, scene_html, write_glb, write_html
from evograsp.view.page import render_page
from tiny import synthetic_grasps

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def grasp_file(tmp_path_factory) -> Path:
    return synthetic_grasps(tmp_path_factory.mktemp("view"), per_object=3)


@pytest.fixture(scope="module")
def scenes(grasp_file):
    gs = GraspSet.load(grasp_file)
    out = []
    for k, ref in enumerate(gs.objects):
        mesh, _ = load_mesh(ref.mesh, ref.scale)
        idx = gs.indices_of(k)
        out.append(
            grasp_scene(
                mesh, gs.poses[idx], labels=[1, -1, 0], suc6=[True, False, None], pen_mm=[1.5, 3.0, None], name=ref.name
            )
        )
    return out


def test_hand_meshes_sit_where_mujoco_puts_its_visual_geoms(scenes, grasp_file):
    model = mujoco.MjModel.from_xml_string(canonical_hand_xml(visual_meshes=True))
    data = mujoco.MjData(model)
    pose = GraspSet.load(grasp_file).poses[:3]
    for k in range(3):
        data.mocap_pos[0] = pose[k, :3].numpy()
        data.mocap_quat[0] = matrix_to_quat(rot6d_to_matrix(pose[k, 3:9])).numpy()
        data.qpos[:] = pose[k, 9:].numpy()
        mujoco.mj_kinematics(model, data)
        ours = scenes[0].hand_mesh(k).vertices
        ref = []
        for g in range(model.ngeom):
            if model.geom(g).name.startswith("robot0:V_") and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
                mid = model.geom_dataid[g]
                v = model.mesh_vert[model.mesh_vertadr[mid] : model.mesh_vertadr[mid] + model.mesh_vertnum[mid]]
                ref.append(v @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
        ref = np.concatenate(ref)
        assert ours.shape == ref.shape and np.abs(ours - ref).max() < 1e-5
    assert len(hand_parts()) == 23 and sum(len(p.faces) for p in hand_parts()) > 30_000


def test_scene_input_is_checked():
    mesh = trimesh.creation.box((0.05, 0.05, 0.05))
    with pytest.raises(InputError, match="shape"):
        grasp_scene(mesh, torch.zeros(3, 30))
    with pytest.raises(InputError, match="2 labels for 3 grasps"):
        grasp_scene(mesh, torch.zeros(3, 33), labels=[1, -1])
    with pytest.raises(InputError, match="faces"):
        grasp_scene(trimesh.Trimesh(), torch.zeros(1, 33))


def test_glb_holds_the_object_and_every_hand_where_the_scene_puts_it(scenes, tmp_path):
    path = write_glb(scenes, tmp_path / "g.glb")
    loaded = trimesh.load(path)
    parts = len(hand_parts())
    # the object once per object, hand parts once per label colour used
    assert len(loaded.geometry) == 2 + 3 * parts
    assert len(loaded.graph.nodes_geometry) == 2 * 3 + 2 * 3 * parts  # grid: one object copy + hand per grasp
    built = build_glb_scene(scenes)
    assert np.allclose(loaded.bounds, built.bounds, atol=1e-5)
    # grasp 0 of object 0 sits in cell (0, 0): its parts together are the scene's hand mesh
    hand = scenes[0].hand_mesh(0)
    nodes = [n for n in built.graph.nodes_geometry if n.startswith(f"{scenes[0].name}_0_grasp0_")]
    verts = np.concatenate(
        [
            built.graph[n][0][:3, :3] @ built.geometry[built.graph[n][1]].vertices.T + built.graph[n][0][:3, 3:]
            for n in nodes
        ],
        1,
    ).T
    assert verts.shape == hand.vertices.shape and np.allclose(np.sort(verts, 0), np.sort(hand.vertices, 0), atol=1e-6)
    overlay = trimesh.load(write_glb(scenes, tmp_path / "o.glb", layout="overlay"))
    assert len(overlay.graph.nodes_geometry) == 2 + 2 * 3 * parts
    with pytest.raises(InputError, match="layout"):
        write_glb(scenes, tmp_path / "x.glb", layout="spiral")


def test_html_is_one_self_contained_file(scenes, tmp_path):
    text = write_html(scenes, tmp_path / "v.html", title="a <b> title").read_text()
    assert text.startswith("<!DOCTYPE html>") and "a &lt;b&gt; title" in text
    for ref in ("http://", "https://", "src=", "@import", "url("):
        assert ref not in text.replace("http://www.w3.org", ""), ref
    assert text.count('id="evograsp-scene"') == 1 and "EvograspViewer" in text
    evil = grasp_scene(
        trimesh.creation.box((0.05, 0.05, 0.05)), torch.zeros(1, 33), titles=["</script><script>alert(1)"]
    )
    assert "</script><script>alert(1)" not in scene_html(evil)


def test_the_page_css_and_js_are_package_files_inlined_into_every_page():
    static = resources.files("evograsp.view") / "static"
    files = {f.name: f.read_text(encoding="utf-8") for f in static.iterdir() if f.is_file()}
    assert {"page.css", "renderer.js", "page.js"} <= set(files)
    pages = [render_page("app", "t"), render_page("static", "t", {"hand": [], "scenes": []})]
    for name, text in files.items():
        assert len(text) > 1000 and all(text in page for page in pages), name
        assert "</script" not in text.lower(), name  # it would end the inline script element early
        if name.endswith(".js") and shutil.which("node"):
            subprocess.run(["node", "--check", str(static / name)], check=True)  # parses as JavaScript
    # an install carries them: every file is matched by the package-data patterns setuptools globs
    patterns = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["evograsp"]
    package = Path(str(resources.files("evograsp")))
    shipped = {p for pattern in patterns for p in package.glob(pattern)}
    assert {package / "view" / "static" / name for name in files} <= shipped


def test_view_command_writes_files_and_says_what_is_missing(grasp_file, tmp_path):
    from evograsp.cli import main

    html, glb = tmp_path / "out.html", tmp_path / "out.glb"
    assert main(["view", str(grasp_file), "--html", str(html), "--glb", str(glb), "--limit", "2"]) == 0
    assert html.stat().st_size > 100_000 and trimesh.load(glb).geometry
    gs = GraspSet.load(grasp_file)
    gs.extras.update(label=torch.tensor([1, -1, 0] * 2), suc6=torch.tensor([True, False] * 3), pen_mm=torch.arange(6.0))
    labelled = gs.save(tmp_path / "labelled.safetensors")
    assert main(["view", str(labelled), "--html", str(html), "--object", "cylinder"]) == 0
    text = html.read_text()
    start = text.index('id="evograsp-scene">') + len('id="evograsp-scene">')
    payload = json.loads(text[start : text.index("</script>", start)])
    (scene,) = payload["scenes"]
    assert scene["name"] == "cylinder" and [g["title"] for g in scene["grasps"]] == ["grasp 3", "grasp 4", "grasp 5"]
    assert [(g["label"], g["suc6"], g["pen_mm"]) for g in scene["grasps"]] == [
        (1, False, 3.0),
        (-1, True, 4.0),
        (0, False, 5.0),
    ]
    assert main(["view", str(grasp_file)]) == 2
    assert main(["view", str(grasp_file), "--html", str(html), "--object", "teapot"]) == 2
    assert main(["view", str(tmp_path / "none.safetensors"), "--html", str(html)]) == 2


# ---- in a real headless browser -------------------------------------------------------------------


def canvas_pixels(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.locator("#view").screenshot())).convert("RGB")).astype(int)


def hand_pixels(px: np.ndarray, rgb) -> int:
    """Pixels of roughly one hue (the shading scales it, so compare normalised colours)."""
    flat = px.reshape(-1, 3)
    s = flat.sum(1, keepdims=True).clip(1)
    want = np.asarray(rgb, dtype=float) / sum(rgb)
    return int(((np.abs(flat / s - want).max(1) < 0.03) & (flat.sum(1) < 600)).sum())


@pytest.mark.slow
def test_static_html_opens_offline_draws_and_requests_nothing(browser, scenes, tmp_path):
    path = write_html(scenes, tmp_path / "v.html")
    ctx = browser.new_context(viewport={"width": 900, "height": 600})
    requests, errors = [], []
    ctx.route(
        "**/*",
        lambda route: (
            requests.append(route.request.url),
            route.continue_() if route.request.url == path.as_uri() else route.abort(),
        ),
    )
    page = ctx.new_page()
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri())
    page.wait_for_function("window.evograsp && window.evograsp.viewer.frames > 0", timeout=30_000)
    page.wait_for_timeout(300)
    assert requests == [path.as_uri()] and errors == []
    assert page.locator("#grasps .chip").count() == 3 and page.locator("#verdict").inner_text().startswith("sim: holds")
    px = canvas_pixels(page)
    assert px.std() > 20 and len(np.unique(px.reshape(-1, 3), axis=0)) > 100  # not blank
    assert hand_pixels(px, (61, 179, 112)) > 500  # grasp 1 is preferred: a green hand
    page.locator("#btn-next").click()
    page.wait_for_timeout(300)
    assert hand_pixels(canvas_pixels(page), (217, 84, 79)) > 500  # grasp 2: red
    page.select_option("#object", "1")
    assert "cylinder" in page.locator("#subtitle").inner_text()
    page.screenshot(path=str(tmp_path / "static.png"))
    ctx.close()


def test_served_viewer_is_the_same_page(browser, scenes):
    from evograsp.view.server import WebServer, page_routes

    server = WebServer(page_routes(scene_html(scenes, mode="serve"))).start()
    try:
        page = browser.new_page()
        page.goto(server.url)
        page.wait_for_function("window.evograsp && window.evograsp.viewer.frames > 0", timeout=30_000)
        assert page.locator("#grasps .chip").count() == 3 and page.evaluate("document.body.dataset.mode") == "serve"
        assert page.request.get(server.url + "nope").status == 404
        page.close()
    finally:
        server.stop()


# ---- a table under the object (`evograsp grasp --table`) -----------------------------------------


def _decoded(entry: dict) -> tuple[np.ndarray, np.ndarray]:
    import base64

    v = np.frombuffer(base64.b64decode(entry["positions"]), "<f4").reshape(-1, 3)
    return v, np.frombuffer(base64.b64decode(entry["indices"]), "<u4").reshape(-1, 3)


def test_a_file_with_a_table_draws_it_at_its_height_and_one_without_draws_none(grasp_file, tmp_path):
    from evograsp.cli import main
    from evograsp.commands.view_cmd import load_scenes
    from evograsp.data.table import Table
    from evograsp.view import scene_payload
    from evograsp.view.glb import TABLE_RGBA

    plain = load_scenes(grasp_file)
    assert all(s.table is None and s.table_mesh() is None for s in plain)
    assert all("table" not in s for s in scene_payload(plain)["scenes"])  # the payload as it always was
    assert not any(name.startswith("table") for name in build_glb_scene(plain).geometry)
    gs = GraspSet.load(grasp_file)
    gs.info["table"] = Table().to_info(-0.2)
    tabled = load_scenes(gs.save(tmp_path / "table.safetensors"))
    payload = scene_payload(tabled)
    for s, entry in zip(tabled, payload["scenes"], strict=True):
        t = entry["table"]
        assert (t["height"], t["normal"]) == (-0.2, [0.0, 0.0, 1.0])
        v, f = _decoded(t)
        assert len(f) == 12 and np.isclose(v[:, 2].max(), -0.2) and v[:, 2].min() < -0.2  # its top face at z
        lo, hi = s.vertices[:, :2].min(0), s.vertices[:, :2].max(0)
        assert (v[:, :2].min(0) < lo - 0.04).all() and (v[:, :2].max(0) > hi + 0.04).all()  # beyond the footprint
        assert entry["grasps"] == scene_payload([s])["scenes"][0]["grasps"]
    json.loads(json.dumps(payload, allow_nan=False))  # strict JSON
    # no height recorded: at each mesh's lowest vertex, where the judge puts it
    gs.info["table"] = {"height": None, "normal": [0, 0, 1]}
    low = load_scenes(gs.save(tmp_path / "low.safetensors"))
    assert [s.table for s in low] == [pytest.approx(float(s.vertices[:, 2].min())) for s in low]
    # the GLB: one translucent table per object under every copy of it, its top at the table's height
    glb = tmp_path / "table.glb"
    assert main(["view", str(tmp_path / "table.safetensors"), "--glb", str(glb), "--limit", "2"]) == 0
    loaded = trimesh.load(glb)
    tables = [n for n in loaded.graph.nodes_geometry if loaded.graph[n][1].startswith("table_")]
    assert len(tables) == 2 * 2  # grid: one cell per grasp
    for n in tables:
        matrix, geom = loaded.graph[n]
        top = (loaded.geometry[geom].vertices @ matrix[:3, :3].T + matrix[:3, 3])[:, 2].max()
        assert top == pytest.approx(-0.2, abs=1e-6)
        material = loaded.geometry[geom].visual.material
        assert tuple(material.baseColorFactor) == TABLE_RGBA and material.alphaMode == "BLEND"
    overlay = build_glb_scene(tabled, layout="overlay")
    assert sum(overlay.graph[n][1].startswith("table_") for n in overlay.graph.nodes_geometry) == 2


def test_the_page_draws_the_table_translucent_under_the_object(browser, tmp_path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    pose = torch.zeros(1, 33)
    pose[0, :3] = torch.tensor([0.0, 0.0, 2.0])  # the hand far out of view: only the object and the table
    pose[0, 3:9] = torch.tensor([1.0, 0, 0, 0, 1, 0])
    shots = {}
    for name, table in (("bare", None), ("table", -0.025)):
        page = browser.new_page(viewport={"width": 600, "height": 400})
        errors: list[str] = []
        page.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
        page.goto(write_html(grasp_scene(box, pose, table=table), tmp_path / f"{name}.html").as_uri())
        page.wait_for_function("window.evograsp && window.evograsp.viewer.frames > 0", timeout=30_000)
        page.wait_for_timeout(200)
        assert errors == [] and page.evaluate("window.evograsp.viewer.table === null") == (table is None)
        shots[name] = canvas_pixels(page)
        if table is not None:
            assert "on a table at z = -0.025 m" in page.locator("#subtitle").inner_text()
        page.close()
    changed = np.abs(shots["table"] - shots["bare"]).sum(-1) > 30
    assert changed.mean() > 0.02  # the table shows around the object
    background = shots["bare"][0, 0]
    tinted = shots["table"][changed]
    assert (tinted.sum(-1) < background.sum()).all()  # a grey, translucent box over the light background
