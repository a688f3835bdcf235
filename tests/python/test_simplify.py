"""MeshSimplification (Listing 9) on a Mesh and on a ChunkedMesh, `meshpipe simplify` and
`meshpipe compare`."""

import os
import shutil
import subprocess

import numpy as np
import pytest

import meshpipe as mp

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data")
BUNNY = os.path.abspath(os.path.join(DATA, "bunny.obj"))
needs_bunny = pytest.mark.skipif(not os.path.exists(BUNNY), reason="no shared bunny")


@needs_bunny
def test_listing9_as_printed_keeps_the_locked_boundary():
    from meshpipe import MeshSimplification

    mesh = mp.load(BUNNY)
    rim = mesh.select_boundary_vertices()
    rim_points = {tuple(mesh.points()[v.idx()]) for v in rim.selected() if not mesh.is_isolated(v)}
    locked = mesh.select_boundary_vertices().invert()  # only these may move
    r = MeshSimplification.simplify(mesh, locked, n_vertices=8_000, aspect_ratio=10,
                                    edge_length=0, max_valence=0, normal_deviation=0,
                                    hausdorff_error=0)
    assert r["faces_after"] < r["faces_before"] / 4
    # the vertices asked for, exactly; the bunny's 1113 vertices no face uses are removed
    assert mesh.n_vertices() == 8_000 and r["vertices_after"] == 8_000
    assert r["target_vertices"] == 8_000 and r["target_faces"] == 0 and r["target_met"]
    assert sum(mesh.is_isolated(v) for v in mesh.vertices()) == 0
    assert r["unreferenced_removed"] == 1113
    assert mesh.is_valid_topology()
    pts = {tuple(p) for p in mesh.points()}
    assert rim_points <= pts  # every boundary vertex kept, bit for bit
    assert mesh.select_boundary_edges().n_selected() == 223
    # kept on request, and counted by n_vertices
    mesh = mp.load(BUNNY)
    r = MeshSimplification.simplify(mesh, n_vertices=8_000, keep_unreferenced=True)
    assert mesh.n_vertices() == 8_000 and r["unreferenced_removed"] == 0
    assert sum(mesh.is_isolated(v) for v in mesh.vertices()) == 1113


def bunny_store(tmp_path):
    """The bunny as a store of about 87 chunks, opened with a 2 MiB cache; (mesh, path)."""
    store = str(tmp_path / "b.mps")
    mp.import_mesh(BUNNY, store, chunk_faces=800)
    return mp.open(store, memory="2M"), store


@needs_bunny
def test_a_vertex_target_is_met_on_a_store_and_must_leave_room_for_the_surface(tmp_path):
    mesh, _ = bunny_store(tmp_path)
    r = mp.MeshSimplification.simplify(mesh, n_vertices=4_000)
    assert abs(mesh.n_vertices() - 4_000) <= 40 and r["target_met"]
    mesh = mp.load(BUNNY)
    with pytest.raises(ValueError, match="1113 vertices are used by no face"):
        mp.MeshSimplification.simplify(mesh, n_vertices=1_000, keep_unreferenced=True)
    assert mesh.n_faces() == 69451  # unchanged
    r = mp.MeshSimplification.simplify(mesh, n_vertices=1_000)  # they go by default
    assert mesh.n_vertices() == 1_000 and r["unreferenced_removed"] == 1113


@needs_bunny
def test_ratio_on_a_store_meets_the_target_and_commits(tmp_path):
    mesh, store = bunny_store(tmp_path)
    r = mp.MeshSimplification.simplify(mesh, ratio=0.1)
    assert abs(mesh.n_faces() - 6945) <= 70
    assert len(r["passes"]) >= 2 and r["passes"][0]["chunks"] > r["passes"][-1]["chunks"]
    mesh.commit()
    again = mp.open(store)
    assert again.n_faces() == mesh.n_faces()
    out = str(tmp_path / "b.ply")
    again.export(out)
    assert mp.load(out).is_valid_topology()


@needs_bunny
def test_cost_volume_is_the_default_and_quadric_an_option():
    faces = {}
    for cost in (None, "volume", "quadric"):
        mesh = mp.load(BUNNY)
        kw = {} if cost is None else {"cost": cost}
        r = mp.MeshSimplification.simplify(mesh, ratio=0.1, **kw)
        assert abs(r["faces_after"] - 6945) <= 70 and mesh.is_valid_topology()
        faces[cost] = np.asarray(mesh.face_indices())
        pts = np.asarray(mesh.points())
        faces[cost] = (faces[cost].tobytes(), pts.tobytes())
    assert faces[None] == faces["volume"]  # the default is the volume cost
    assert faces["quadric"] != faces["volume"]
    with pytest.raises(ValueError, match="cost"):
        mp.MeshSimplification.simplify(mp.load(BUNNY), ratio=0.1, cost="volumes")


def test_bad_arguments_raise():
    mesh = mp.Mesh()
    with pytest.raises(ValueError):
        mp.MeshSimplification.simplify(mesh, ratio=2.0)
    with pytest.raises(ValueError):
        mp.MeshSimplification.simplify(mesh, mesh.empty_face_selection())


def test_a_non_finite_position_is_refused_and_the_mesh_kept():
    # a numpy edit that left a NaN: refused by name, nothing changed; fixed, it simplifies
    n = 30
    xs, ys = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    pts = np.c_[xs.ravel(), ys.ravel(), 0.1 * np.sin(0.4 * xs.ravel())]
    a = (np.arange(n - 1)[None, :] + n * np.arange(n - 1)[:, None]).ravel()
    tris = np.r_[np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]]
    mesh = mp.triangle_mesh(pts, tris)
    mesh.points()[100] = [np.nan, 3.0, 0.0]
    before = np.array(mesh.points())
    with pytest.raises(ValueError, match="vertex 100 has a non-finite position"):
        mp.MeshSimplification.simplify(mesh, ratio=0.1)
    assert mesh.n_faces() == len(tris)
    np.testing.assert_array_equal(np.asarray(mesh.points()), before)  # (NaN equals NaN here)
    mesh.points()[100] = pts[100]
    r = mp.MeshSimplification.simplify(mesh, ratio=0.1)
    assert r["target_met"] and mesh.is_valid_topology()
    assert np.isfinite(np.asarray(mesh.points())).all()


def wavy_grid(n):
    xs, ys = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    pts = np.c_[xs.ravel(), ys.ravel(), 2.0 * np.sin(0.2 * xs.ravel()) * np.cos(0.15 * ys.ravel())]
    a = (np.arange(n - 1)[None, :] + n * np.arange(n - 1)[:, None]).ravel()
    tris = np.r_[np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]]
    return mp.triangle_mesh(pts, tris)


def test_a_store_keeps_its_passes_as_levels_of_detail(tmp_path):
    ply, store = str(tmp_path / "g.ply"), str(tmp_path / "g.mps")
    mp.save(wavy_grid(120), ply)
    mp.import_mesh(ply, store, chunk_faces=1000)
    mesh = mp.open(store, memory="4M")
    faces_before = mesh.n_faces()
    r = mp.MeshSimplification.simplify(mesh, ratio=0.05, keep_levels=True)
    levels = mesh.lod_levels()
    assert len(r["passes"]) >= 2 and len(levels) == len(r["passes"]) + 1
    assert levels[0]["faces"] == faces_before and levels[0]["error"] == 0
    assert levels[-1]["faces"] == mesh.n_faces() and levels[-1]["parent"] == []
    assert levels[-1]["chunks"] == mesh.n_chunks()
    for fine, coarse in zip(levels, levels[1:]):
        assert coarse["faces"] <= fine["faces"] and coarse["error"] >= fine["error"]
        assert len(fine["parent"]) == fine["chunks"]
        assert set(fine["parent"]) == set(range(coarse["chunks"]))  # every chunk has children
        for c, p in enumerate(fine["parent"]):  # errors grow towards the root
            assert coarse["chunk_error"][p] >= fine["chunk_error"][c]
    for k, level in enumerate(levels):
        parts = [mesh.lod_chunk(k, i) for i in range(level["chunks"])]
        assert all(p.is_valid_topology() for p in parts)
        assert sum(p.n_faces() for p in parts) == level["faces"]
    with pytest.raises(ValueError, match="level"):
        mesh.lod_chunk(len(levels), 0)
    mesh.commit()
    assert [lv["faces"] for lv in mp.open(store).lod_levels()] == [lv["faces"] for lv in levels]
    with pytest.raises(ValueError, match="keep_levels"):  # in memory: nowhere to keep them
        mp.MeshSimplification.simplify(wavy_grid(20), ratio=0.5, keep_levels=True)
    # the CLI: store to store, the levels listed by info; files have no store to keep them in
    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    out = str(tmp_path / "o.mps")
    r = subprocess.run([exe, "simplify", store, out, "--ratio", "0.5", "--memory", "4M",
                        "--keep-levels"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    n = len(mp.open(out).lod_levels())
    assert n >= 2 and f"kept {n} levels of detail" in r.stdout
    r = subprocess.run([exe, "info", out], capture_output=True, text=True)
    assert r.returncode == 0 and f"levels of detail       {n}:" in r.stdout, r.stdout
    r = subprocess.run([exe, "verify", out], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    r = subprocess.run([exe, "simplify", ply, str(tmp_path / "x.ply"), "--ratio", "0.5",
                        "--keep-levels"], capture_output=True, text=True)
    assert r.returncode == 2 and "--keep-levels" in r.stderr


@needs_bunny
def test_cli_simplify_and_compare(tmp_path):
    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    if not exe:
        pytest.skip("no meshpipe executable")
    out = str(tmp_path / "b10.ply")
    r = subprocess.run([exe, "simplify", BUNNY, out, "--faces", "6945"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert 6940 <= mp.load(out).n_faces() <= 6945
    r = subprocess.run([exe, "compare", BUNNY, out, "--samples", "200000"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    line = [x for x in r.stdout.splitlines() if x.startswith("symmetric")][0]
    pct = float(line.split("max")[1].split("(")[1].split("%")[0])
    assert 0 < pct < 0.5  # the bunny at 10%: about 0.2% of the diagonal
    # a store in, a store out; the input store is left as it was
    store = str(tmp_path / "b.mps")
    mp.import_mesh(BUNNY, store, chunk_faces=2000)
    r = subprocess.run([exe, "simplify", store, str(tmp_path / "s.mps"), "--ratio", "0.05",
                        "--memory", "16M"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert mp.open(store).n_faces() == 69451
    assert abs(mp.open(str(tmp_path / "s.mps")).n_faces() - 3473) <= 35
    r = subprocess.run([exe, "simplify", BUNNY, str(tmp_path / "x.ply")], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "target" in r.stderr
    r = subprocess.run([exe, "simplify", BUNNY, str(tmp_path / "x.ply"), "--ratio", "0.1",
                        "--cost", "fast"], capture_output=True, text=True)
    assert r.returncode == 2 and "--cost" in r.stderr and "fast" in r.stderr
    r = subprocess.run([exe, "simplify", BUNNY, str(tmp_path / "q.ply"), "--ratio", "0.1",
                        "--cost", "quadric"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert abs(mp.load(str(tmp_path / "q.ply")).n_faces() - 6945) <= 70


def _simplify_synth_store_in_budget(tmp_path, faces, ratio, memory):
    """meshpipe synth + import (chunks of 131k faces) + simplify --ratio --memory; returns the
    input's faces, the output's faces, the simplify output and its peak RSS in MiB."""
    import re

    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    if not exe:
        pytest.skip("no meshpipe executable")
    ply, store, out = tmp_path / "s.ply", tmp_path / "s.mps", tmp_path / "o.mps"
    for args in (["synth", str(ply), "--faces", str(faces), "--seed", "3"],
                 ["import", str(ply), str(store)]):
        r = subprocess.run([exe] + args, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    ply.unlink()
    before = mp.open(str(store)).n_faces()
    r = subprocess.run([exe, "simplify", str(store), str(out), "--ratio", str(ratio), "--memory",
                        memory], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    peak = float(re.search(r"peak memory ([0-9.]+) MiB", r.stdout).group(1))
    return before, mp.open(str(out)).n_faces(), r.stdout, peak


def test_cli_simplify_of_a_store_stays_within_its_memory_budget(tmp_path):
    # a 1M-face scan in chunks of 131k faces, simplified within 64 MiB in all: the threads
    # are as many as the budget holds the chunks' working sets of (before: 113 MiB, both
    # threads with the cache at 60%)
    faces, after, stdout, peak = _simplify_synth_store_in_budget(tmp_path, 1000000, 0.02, "64M")
    assert peak <= 64, stdout
    assert abs(after - 0.02 * faces) <= 0.0002 * faces


def test_cli_simplify_of_a_store_to_a_result_many_chunks_big_stays_within_its_budget(tmp_path):
    # a 4M-face scan in 32 chunks to half its faces within 200 MiB: the result can never be
    # one chunk, so every pass decodes, rebuilds and evicts chunks of changing sizes (before
    # the mesh arrays had pages of their own, malloc kept the holes this left: 223 MiB)
    faces, after, stdout, peak = _simplify_synth_store_in_budget(tmp_path, 4000000, 0.5, "200M")
    assert stdout.count("  pass ") >= 2, stdout
    assert peak <= 200, stdout
    assert abs(after - 0.5 * faces) <= 0.01 * faces


@needs_bunny
def test_cli_simplify_a_file_too_big_for_the_budget_goes_out_of_core(tmp_path):
    # 69k faces do not fit 8 MiB in memory: imported into a temporary store beside the
    # output, simplified chunk by chunk, exported; the temporary store is gone after
    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    if not exe:
        pytest.skip("no meshpipe executable")
    out = tmp_path / "b10.ply"
    r = subprocess.run([exe, "simplify", BUNNY, str(out), "--ratio", "0.1", "--memory", "8M"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "out of core" in r.stdout
    assert abs(mp.load(str(out)).n_faces() - 6945) <= 70
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b10.ply"]
    r = subprocess.run([exe, "compare", BUNNY, str(out), "--samples", "200000"],
                       capture_output=True, text=True)
    line = [x for x in r.stdout.splitlines() if x.startswith("symmetric")][0]
    assert 0 < float(line.split("max")[1].split("(")[1].split("%")[0]) < 0.5


@needs_bunny
def test_fit_iterations_moves_only_free_vertices():
    # fitting on (the default) moves the free vertices; off keeps the quadric placements;
    # either way the locked rim stays bit for bit
    results = {}
    for fit in (0, 2):
        mesh = mp.load(BUNNY)
        rim = {tuple(mesh.points()[v.idx()]) for v in mesh.select_boundary_vertices().selected()
               if not mesh.is_isolated(v)}
        r = mp.MeshSimplification.simplify(mesh, ratio=0.1, lock_boundary=True,
                                           fit_iterations=fit)
        assert abs(r["faces_after"] - 6945) <= 70
        pts = {tuple(p) for p in mesh.points()}
        assert rim <= pts
        results[fit] = np.array(sorted(pts))
    assert results[0].shape != results[2].shape or not np.array_equal(results[0], results[2])


@needs_bunny
def test_compare_in_python_on_meshes_and_stores(tmp_path):
    # simplify, then measure in the same script: the figures `meshpipe compare` prints, on a
    # Mesh or a store alike
    original = mp.load(BUNNY)
    mesh = mp.load(BUNNY)
    mp.MeshSimplification.simplify(mesh, ratio=0.1)
    r = mp.compare(original, mesh, samples=200000)
    d = r["diagonal"]
    assert 0 < r["symmetric"]["max"] / d < 0.003  # about 0.22% of the diagonal
    assert 0 < r["symmetric"]["mean"] / d < 0.00015
    assert r["symmetric"]["max"] == max(r["a_to_b"]["max"], r["b_to_a"]["max"])
    assert r["a_to_b"]["samples"] >= 200000 and r["a_to_b"]["edge_samples"] > 0
    assert "Hausdorff" in r["text"]
    # where the largest distance is: a point of the surface it was sampled on, that far from
    # the other one (here the simplified surface is the farther)
    far = r["b_to_a"] if r["b_to_a"]["max"] > r["a_to_b"]["max"] else r["a_to_b"]
    assert r["symmetric"]["max_at"] == far["max_at"] and len(far["max_at"]) == 3
    lo, hi = np.min(original.points(), axis=0), np.max(original.points(), axis=0)
    assert np.all(np.array(far["max_at"]) >= lo - 0.01 * d)
    assert np.all(np.array(far["max_at"]) <= hi + 0.01 * d)
    assert "largest distance at" in r["text"]
    assert original.n_faces() == 69451 and abs(mesh.n_faces() - 6945) <= 70  # (lent, given back)
    # the simplified mesh as a store of many chunks: the samples on the original are the same,
    # so is every distance from them
    out = str(tmp_path / "s.ply")
    mp.save(mesh, out)
    store = str(tmp_path / "s.mps")
    mp.import_mesh(out, store, chunk_faces=500)
    chunked = mp.open(store)
    assert chunked.n_chunks() > 4
    rs = mp.compare(original, chunked, samples=200000)
    assert rs["a_to_b"]["samples"] == r["a_to_b"]["samples"]
    assert abs(rs["a_to_b"]["max"] - r["a_to_b"]["max"]) <= 1e-6 * d  # (the PLY's floats)
    assert abs(rs["a_to_b"]["mean"] - r["a_to_b"]["mean"]) <= 1e-6 * d
    # a surface against itself: nothing apart
    same = mp.compare(original, original, samples=10000)
    assert same["symmetric"]["max"] < 1e-12 * d
    assert original.n_faces() == 69451
    with pytest.raises(TypeError, match="Mesh or ChunkedMesh"):
        mp.compare(original, "bunny.obj")


def test_a_run_that_cannot_reach_the_target_says_so(tmp_path):
    # a grid whose points all lie on one line: every face has zero area, no collapse can keep
    # the faces from flipping, so the run stops where it began, and says so
    n = 12
    path = str(tmp_path / "flat.ply")
    with open(path, "w") as f:
        f.write("ply\nformat ascii 1.0\nelement vertex %d\nproperty double x\nproperty double y\n"
                "property double z\nelement face %d\nproperty list uchar int vertex_indices\n"
                "end_header\n" % (n * n, 2 * (n - 1) ** 2))
        for i in range(n):
            for j in range(n):
                f.write("%d 0 0\n" % (i + j))
        for i in range(n - 1):
            for j in range(n - 1):
                a = i * n + j
                f.write("3 %d %d %d\n3 %d %d %d\n" % (a, a + n, a + 1, a + 1, a + n, a + n + 1))
    mesh = mp.load(path)
    r = mp.MeshSimplification.simplify(mesh, ratio=0.1)
    assert r["target_faces"] == 24 and r["faces_after"] == 242 and not r["target_met"]
    if os.path.exists(BUNNY):
        good = mp.MeshSimplification.simplify(mp.load(BUNNY), ratio=0.5)
        assert good["target_met"] and good["target_faces"] == 34726  # (half of 69451, rounded)
    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    if exe:
        p = subprocess.run([exe, "simplify", path, str(tmp_path / "o.ply"), "--ratio", "0.1"],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        assert "stopped above the target of 24 faces" in p.stdout


def test_simplify_file_from_python(tmp_path):
    """MeshSimplification.simplify_file is `meshpipe simplify`: files in memory or out of core,
    stores into a new store; the output appears complete, the input untouched."""
    import numpy as np

    n = 60
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    pts = np.stack([x.ravel(), y.ravel(), 0.05 * np.sin(8 * x.ravel())], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    ply = str(tmp_path / "g.ply")
    mp.Mesh.from_arrays(pts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])).save(ply)
    faces = 2 * n * n
    out = str(tmp_path / "g10.ply")
    r = mp.MeshSimplification.simplify_file(ply, out, ratio=0.1)
    assert not r["out_of_core"] and abs(mp.load(out).n_faces() - faces // 10) <= faces // 100
    out2 = str(tmp_path / "g10b.ply")
    r = mp.MeshSimplification.simplify_file(ply, out2, ratio=0.1, memory="1M")  # too big for it
    assert r["out_of_core"] and abs(mp.load(out2).n_faces() - faces // 10) <= faces // 50
    assert [p for p in os.listdir(tmp_path) if ".tmp-" in p or ".partial-" in p] == []
    store = str(tmp_path / "g.mps")
    mp.import_mesh(ply, store, chunk_faces=1000)
    small = str(tmp_path / "g10.mps")
    r = mp.MeshSimplification.simplify_file(store, small, ratio=0.1, memory="64M")
    assert mp.open(store).n_faces() == faces and mp.open(small).n_faces() == r["faces_after"]
    with pytest.raises(ValueError, match="exists already"):
        mp.MeshSimplification.simplify_file(store, small, ratio=0.5)
    with pytest.raises(ValueError, match="both be files or both stores"):
        mp.MeshSimplification.simplify_file(ply, str(tmp_path / "x.mps"), ratio=0.5)
