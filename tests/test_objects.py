"""Objects: validation at the boundary, watertightness, point clouds, the SDF grid, the cache, convex pieces."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
import torch
import trimesh

from evograsp.errors import InputError
from evograsp.objects import load_object, object_from_mesh
from evograsp.objects import object as object_module
from evograsp.objects.mesh import load_mesh
from evograsp.objects.sampling import farthest_point_sampling, surface_point_cloud
from evograsp.objects.sdf import COLLISION_BAND, SDFGrid, exact_sdf, grid_sdf, pieces_distance


@pytest.fixture()
def private_cache(tmp_path, monkeypatch):
    path = tmp_path / "cache"
    monkeypatch.setenv("EVOGRASP_CACHE", str(path))
    return path


def box(extents=(0.06, 0.04, 0.03)) -> trimesh.Trimesh:
    return trimesh.creation.box(extents)


def l_prism() -> trimesh.Trimesh:
    """A non-convex L-shaped prism (6 × 6 × 2 cm)."""
    verts = np.array([[0, 0], [0.06, 0], [0.06, 0.02], [0.02, 0.02], [0.02, 0.06], [0, 0.06]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    return trimesh.creation.extrude_triangulation(verts, faces, 0.02)


def refused(path, **kw) -> str:
    with pytest.raises(InputError) as e:
        load_mesh(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg
    return msg


# --- bad input --------------------------------------------------------------------------------------


def test_mesh_in_millimetres_suggests_scale(tmp_path):
    path = tmp_path / "mug_mm.stl"
    box((60.0, 40.0, 30.0)).export(path)
    msg = refused(path)
    assert "millimetres" in msg and "--scale 0.001" in msg
    mesh, _ = load_mesh(path, scale=0.001)  # the suggested fix works
    assert np.allclose(mesh.extents, (0.06, 0.04, 0.03))


def test_too_small_and_too_large_meshes(tmp_path):
    box((0.004, 0.004, 0.004)).export(tmp_path / "tiny.stl")
    assert "outside 1–60 cm" in refused(tmp_path / "tiny.stl")
    box((2.0, 1.0, 1.0)).export(tmp_path / "huge.stl")
    assert "--scale 0.01" in refused(tmp_path / "huge.stl")  # 2 m: probably centimetres


def test_empty_mesh(tmp_path):
    (tmp_path / "empty.obj").write_text("")
    assert "empty" in refused(tmp_path / "empty.obj")
    (tmp_path / "points.obj").write_text("v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\n")
    assert "empty" in refused(tmp_path / "points.obj")


def test_nan_vertices(tmp_path):
    (tmp_path / "nan.obj").write_text(
        "v nan 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n"
    )
    assert "NaN" in refused(tmp_path / "nan.obj")
    bad = box()
    bad.vertices[0, 1] = np.inf
    with pytest.raises(InputError, match="NaN or infinite"):
        object_from_mesh(bad, "inf-box")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb"])
def test_unreadable_file(tmp_path, suffix, monkeypatch):
    # As on a fresh install: trimesh's optional text-encoding detector is absent, which it reaches
    # for when binary bytes are not UTF-8 text.
    monkeypatch.setitem(sys.modules, "charset_normalizer", None)
    path = tmp_path / f"garbage{suffix}"
    path.write_bytes(np.random.default_rng(0).bytes(512))
    msg = refused(path)
    # trimesh reads some random bytes as no mesh at all, others not at all: refused either way, in plain words
    assert ("cannot read mesh" in msg or "empty" in msg) and "ModuleNotFoundError" not in msg


def test_missing_file_and_unknown_format(tmp_path):
    assert "not found" in refused(tmp_path / "nope.obj")
    (tmp_path / "mesh.xyz").write_text("0 0 0\n")
    assert "unsupported mesh format" in refused(tmp_path / "mesh.xyz")


def test_bad_scale(tmp_path):
    box().export(tmp_path / "b.stl")
    for s in (0.0, -1.0, float("nan")):
        assert "scale" in refused(tmp_path / "b.stl", scale=s)


@pytest.mark.parametrize("suffix", [".obj", ".stl", ".ply", ".glb"])
def test_formats_load_alike(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    box().export(path)
    mesh, info = load_mesh(path)
    assert np.allclose(sorted(mesh.extents), sorted((0.06, 0.04, 0.03)), atol=1e-6)
    assert info.watertight and not info.repaired and abs(mesh.volume - 0.06 * 0.04 * 0.03) < 1e-9


# --- watertightness -----------------------------------------------------------------------------------


def test_small_hole_is_repaired(private_cache):
    b = box()
    open_box = trimesh.Trimesh(b.vertices, b.faces[1:], process=False)
    assert not open_box.is_watertight
    obj = object_from_mesh(open_box, "open-box")
    assert obj.info.repaired and obj.info.watertight and obj.mesh.is_watertight


def test_open_mesh_is_reported_and_still_signed(private_cache):
    """A cylinder without its top cap cannot be closed by hole filling: it is kept, reported, and the
    winding-number sign still puts its inside inside, with exact distances."""
    c = trimesh.creation.cylinder(0.03, 0.08, sections=32)
    open_cyl = trimesh.Trimesh(c.vertices, c.faces[c.face_normals[:, 2] < 0.9], process=False)
    obj = object_from_mesh(open_cyl, "open-cylinder")
    assert obj.info.repaired and not obj.info.watertight
    inradius = 0.03 * np.cos(np.pi / 32)  # distance from the axis to the flat side faces
    pts = np.array([[0, 0, 0.0], [0.01, 0, 0], [0.05, 0, 0]])
    assert np.allclose(exact_sdf(obj.mesh, pts), [-inradius, -(inradius - 0.01) * 1.0, 0.05 - 0.03], atol=2e-4)
    assert np.allclose(exact_sdf(obj.mesh, pts[:1]), -inradius, atol=1e-9)
    assert obj.sdf(torch.zeros(1, 3)).item() == pytest.approx(-inradius, abs=1e-6)


# --- exact distances and the grid ---------------------------------------------------------------------


def test_exact_sdf_on_a_box():
    m = box((0.06, 0.04, 0.03))
    pts = np.array([[0, 0, 0.0], [0.02, 0, 0], [0.05, 0, 0], [0.03 + 0.01, 0.02 + 0.01, 0]])
    assert np.allclose(exact_sdf(m, pts), [-0.015, -0.01, 0.02, np.sqrt(2) * 0.01], atol=1e-12)


@pytest.mark.parametrize("shape", ["torus", "overlapping boxes", "open cylinder"])
def test_grid_values_are_the_exact_sdf(shape):
    """The grid builder's sign shortcut (one query per region away from the surface) changes nothing."""
    if shape == "torus":  # the hole is outside, the ring inside: several regions
        mesh = trimesh.creation.torus(0.04, 0.012)
    elif shape == "overlapping boxes":  # like CoACD pieces: winding number 2 where they overlap
        mesh = trimesh.util.concatenate(
            [box((0.05, 0.05, 0.05)), box((0.06, 0.02, 0.02)).apply_translation((0.03, 0, 0))]
        )
    else:
        c = trimesh.creation.cylinder(0.03, 0.08, sections=24)
        mesh = trimesh.Trimesh(c.vertices, c.faces[c.face_normals[:, 2] < 0.9])
    axes = [np.linspace(lo - 0.02, hi + 0.02, 33) for lo, hi in zip(*mesh.bounds)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    exact = exact_sdf(mesh, pts)
    assert (exact < 0).any() and (exact > 0).any()
    assert np.abs(grid_sdf(mesh, axes).reshape(-1) - exact).max() < 1e-12


def _near_surface_points(mesh, n, band, seed=0):
    rng = np.random.default_rng(seed)
    p, nrm = surface_point_cloud(mesh, n, seed, oversample=1)
    return p + nrm * rng.uniform(-band, band, (n, 1))


@pytest.mark.parametrize("shape", ["sphere", "box"])
def test_sdf_grid_error_near_the_surface(shape, private_cache):
    """Loose bounds on primitives (the measured table on real meshes is in docs/FORMAT.md)."""
    mesh = trimesh.creation.icosphere(4, 0.04) if shape == "sphere" else box()
    grid = SDFGrid.from_mesh(mesh)
    assert torch.allclose(grid.voxel, torch.full((3,), 0.002), atol=5e-5)
    pts = _near_surface_points(mesh, 2000, 0.01)
    err = np.abs(grid(torch.tensor(pts, dtype=torch.float32)).numpy() - exact_sdf(mesh, pts))
    bound = 0.1e-3 if shape == "sphere" else 0.8e-3  # trilinear is near exact on smooth parts, errs at edges
    assert err.max() < bound, err.max()
    assert np.median(err) < 0.05e-3


def test_sdf_outside_the_grid_is_an_upper_bound(private_cache):
    mesh = box()
    grid = SDFGrid.from_mesh(mesh)
    far = np.array([[0.5, 0, 0], [0, -0.3, 0.0], [0.2, 0.2, 0.2]])
    exact = exact_sdf(mesh, far)
    got = grid(torch.tensor(far, dtype=torch.float32)).numpy()
    assert (got >= exact - 1e-5).all()
    assert got[0] == pytest.approx(exact[0], abs=1e-5)  # exact along a box normal


def test_sdf_gradient_is_the_surface_normal(private_cache):
    mesh = trimesh.creation.icosphere(4, 0.04)
    grid = SDFGrid.from_mesh(mesh)
    dirs = torch.nn.functional.normalize(torch.randn(200, 3, generator=torch.Generator().manual_seed(0)), dim=-1)
    pts = (dirs * 0.043).requires_grad_(True)
    grid(pts).sum().backward()
    cos = (torch.nn.functional.normalize(pts.grad, dim=-1) * dirs).sum(-1)
    assert cos.min() > 0.99


def test_sdf_grid_batch_shapes(private_cache):
    grid = SDFGrid.from_mesh(box())
    assert grid(torch.zeros(2, 5, 7, 3)).shape == (2, 5, 7)
    assert grid(torch.zeros(0, 3)).shape == (0,)
    assert grid.deepest(torch.full((4, 6, 3), 0.3)).tolist() == [0, 0, 0, 0]  # nothing can be inside


# --- point clouds -------------------------------------------------------------------------------------


def test_farthest_point_sampling_picks_the_extremes():
    pts = np.linspace(0, 1, 11)[:, None] * np.array([[1.0, 0, 0]])
    assert farthest_point_sampling(pts, 3, start=0).tolist() == [0, 10, 5]
    assert len(farthest_point_sampling(pts, 50)) == 11


def test_surface_point_cloud_is_deterministic_and_spread():
    mesh = trimesh.creation.icosphere(3, 0.05)
    a, na = surface_point_cloud(mesh, 512, seed=0)
    b, nb = surface_point_cloud(mesh, 512, seed=0)
    c, _ = surface_point_cloud(mesh, 512, seed=1)
    assert np.array_equal(a, b) and np.array_equal(na, nb) and not np.array_equal(a, c)
    assert np.abs(exact_sdf(mesh, a)).max() < 1e-9  # on the surface
    assert np.allclose(np.linalg.norm(na, axis=1), 1) and ((a * na).sum(1) > 0).all()  # unit, outward

    def min_gap(p):
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        return (d + np.eye(len(p))).min()

    rnd = mesh.sample(512, seed=0) if "seed" in trimesh.sample.sample_surface.__code__.co_varnames else mesh.sample(512)
    assert min_gap(a) > 2 * min_gap(np.asarray(rnd))  # FPS spreads points evenly


# --- the object and its cache -------------------------------------------------------------------------


def test_object_has_its_parts(private_cache, tmp_path):
    box().export(tmp_path / "box.stl")
    obj = load_object(tmp_path / "box.stl")
    assert obj.name == "box" and obj.points.shape == (2048, 3) and obj.normals.shape == (2048, 3)
    assert obj.points.dtype == torch.float32 and obj.point_cloud().shape == (2048, 6)
    # 5 mm below the top face (away from the medial axis, where trilinear interpolation rounds the crease)
    assert obj.sdf(torch.tensor([[0.0, 0.0, 0.01]])).item() == pytest.approx(-0.005, abs=1e-6)


def test_cache_is_keyed_by_content(private_cache, tmp_path, monkeypatch):
    a = tmp_path / "a" / "mug.stl"
    a.parent.mkdir()
    box().export(a)
    first = load_object(a)
    files = sorted(os.listdir(private_cache / "objects"))
    assert files == [f"{first.key}.npz"]

    # same content under another name and folder: a hit, nothing rebuilt
    b = tmp_path / "b" / "renamed.stl"
    b.parent.mkdir()
    b.write_bytes(a.read_bytes())

    def no_rebuild(*_a, **_k):
        raise AssertionError("cache miss")

    with monkeypatch.context() as m:
        m.setattr(object_module, "surface_point_cloud", no_rebuild)
        m.setattr(object_module.SDFGrid, "from_mesh", no_rebuild)
        second = load_object(b)
    assert second.key == first.key and torch.equal(second.points, first.points)
    assert torch.equal(second.sdf.values, first.sdf.values)

    # edited content, or another scale: a miss
    edited = box((0.06, 0.04, 0.031))
    edited.export(a)
    assert load_object(a).key != first.key
    assert load_object(b, scale=1.1).key != first.key
    assert len(os.listdir(private_cache / "objects")) == 3


def test_convex_parts_of_a_convex_and_a_concave_object(private_cache, monkeypatch):
    convex = object_from_mesh(box(), "box")
    assert len(convex.convex_parts) == 1

    concave = object_from_mesh(l_prism(), "L")
    parts = concave.convex_parts
    assert len(parts) >= 2
    vol = 0.0
    for v, f in parts:
        piece = trimesh.Trimesh(v, f)
        assert piece.volume == pytest.approx(piece.convex_hull.volume, rel=1e-6)  # convex
        vol += piece.volume
    assert vol == pytest.approx(concave.mesh.volume, rel=0.1)
    assert (private_cache / "objects" / f"{concave.key}.parts.npz").is_file()

    monkeypatch.setattr(
        object_module, "convex_decomposition", lambda m: (_ for _ in ()).throw(AssertionError("recomputed"))
    )
    again = object_from_mesh(l_prism(), "L")
    assert [len(v) for v, _ in again.convex_parts] == [len(v) for v, _ in parts]


# --- the object as the simulator collides it ----------------------------------------------------------


def test_pieces_distance_is_exact_inside_and_a_lower_bound_outside():
    piece = trimesh.creation.box((0.02, 0.04, 0.06))
    inverted = (piece.vertices, piece.faces[:, ::-1].copy())  # any winding: planes are oriented outward
    pts = np.random.default_rng(0).uniform(-0.05, 0.05, (400, 3))
    truth = exact_sdf(piece, pts)
    for v, f in [(piece.vertices, piece.faces), inverted]:
        d = pieces_distance([(v, f)], torch.tensor(pts)).numpy()
        assert np.allclose(d[truth < 0], truth[truth < 0], atol=1e-9)
        assert (d[truth >= 0] <= truth[truth >= 0] + 1e-9).all()
    # two pieces: the union's distance, the lesser of the two
    other = trimesh.creation.box((0.02, 0.02, 0.02))
    other.apply_translation((0.03, 0, 0))
    both = pieces_distance([(piece.vertices, piece.faces), (other.vertices, other.faces)], torch.tensor([[0.03, 0, 0]]))
    assert both.item() == pytest.approx(-0.01)


def test_collision_sdf_adds_the_convex_pieces_to_the_mesh(private_cache):
    # an L whose convex pieces are replaced by its hull, which bridges the notch: a point in the notch
    # is outside the mesh but inside what the simulator would collide
    obj = object_from_mesh(l_prism(), "L")
    hull = obj.mesh.convex_hull
    obj._parts = [(np.asarray(hull.vertices), np.asarray(hull.faces))]
    notch = torch.as_tensor(obj.mesh.bounds[0] + [0.035, 0.035, 0.01], dtype=torch.float32)[None]
    assert obj.collision_sdf(notch).item() < 0 < obj.sdf(notch).item()
    assert (obj.collision_sdf.values <= obj.sdf.values).all()  # never farther than the mesh
    far = obj.sdf.values >= COLLISION_BAND
    assert torch.equal(obj.collision_sdf.values[far], obj.sdf.values[far])
    # built once: read back from the cache, same values
    again = object_from_mesh(l_prism(), "L")
    again._parts = obj._parts
    assert torch.equal(again.collision_sdf.values, obj.collision_sdf.values)
