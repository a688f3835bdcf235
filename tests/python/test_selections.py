"""The selection API on in-memory meshes and on stores: the paper's listings 2, 3, 7 and 8 and
the console session of Figure 5, every call compared between the in-memory bunny and the same
bunny imported as a store of many chunks under a budget that forces eviction, Boolean
identities, components and deletion."""

import os
import random

import numpy as np
import pytest

import meshpipe as mp

DATA = os.path.join(os.path.dirname(__file__), "..", "..", "..", "shared", "data")
BUNNY = os.path.abspath(os.path.join(DATA, "bunny.obj"))
KINDS = ("vertex", "halfedge", "edge", "face")
PLURAL = {"vertex": "vertices", "halfedge": "halfedges", "edge": "edges", "face": "faces"}

needs_bunny = pytest.mark.skipif(not os.path.exists(BUNNY), reason="no shared bunny")


# ---------------------------------------------------------------- helpers


def gid(mesh, v):
    p = mesh.position(v)
    return (p.x, p.y, p.z)


def key(mesh, kind, h):
    """Identity of an element independent of the representation and of renumbering: the
    positions of its vertices (the bunny has no two vertices at the same place)."""
    if kind == "vertex":
        return (gid(mesh, h),)
    if kind == "halfedge":
        return (gid(mesh, mesh.from_vertex(h)), gid(mesh, mesh.to_vertex(h)))
    if kind == "edge":
        x = mesh.halfedge(h, 0)
        a, b = gid(mesh, mesh.from_vertex(x)), gid(mesh, mesh.to_vertex(x))
        return (min(a, b), max(a, b))
    f = [gid(mesh, v) for v in mesh.vertices(h)]
    i = f.index(min(f))
    return tuple(f[i:] + f[:i])


def keys(sel):
    out = {key(sel.mesh, sel.kind, h) for h in sel.selected()}
    assert len(out) == sel.n_selected() == len(sel)
    return out


def same(a, b):
    assert repr(a) == repr(b)
    assert keys(a) == keys(b)


def random_sel(mesh, kind, seed):
    """A pseudo-random selection decided by the element's key, so equal on both meshes."""

    def pick(h):
        return hash((seed,) + key(mesh, kind, h)) % 3 == 0

    return getattr(mesh, f"select_{PLURAL[kind]}_by_expr")(pick)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    if not os.path.exists(BUNNY):
        pytest.skip("no shared bunny")
    store = str(tmp_path_factory.mktemp("sel") / "bunny.mps")
    r = mp.import_mesh(BUNNY, store, memory="64M", chunk_faces=600)
    assert r["chunks"] > 50
    return store


@pytest.fixture
def meshes(pair):
    # 1.5 MiB of cache for ~120 chunks: every pass evicts
    return mp.load(BUNNY), mp.open(pair, memory="1536K")


# ---------------------------------------------------------------- the paper


def test_figure5_console_session_on_both(meshes):
    for mesh in meshes:
        s = mesh.select_vertices_by_expr(
            lambda v: mp.distance(mesh.position(v), mp.Vec3(0, 0, 0)) < 0.15
        )
        assert repr(s).startswith("VertexSelection (")
        e = mesh.vertex_to_edge_selection(s)
        assert repr(e).startswith("EdgeSelection (")
        assert e.n_selected() > s.n_selected() > 20000
    same(*[m.select_vertices_by_expr(lambda v, m=m: mp.distance(m.position(v), mp.Vec3(0, 0, 0)) < 0.15) for m in meshes])


def test_listing2_builders_for_every_kind(meshes):
    mem, st = meshes
    for kind in KINDS:
        p = PLURAL[kind]
        same(getattr(mem, f"select_all_{p}")(), getattr(st, f"select_all_{p}")())
        same(getattr(mem, f"select_boundary_{p}")(), getattr(st, f"select_boundary_{p}")())
        ball = mp.Sphere(mp.Vec3(-0.03, 0.1, 0.0), 0.05)
        a, b = getattr(mem, f"select_{p}_inside")(ball), getattr(st, f"select_{p}_inside")(ball)
        assert a.n_selected() > 100
        same(a, b)
        box = mp.Box(mp.Vec3(-0.1, 0.05, -0.1), mp.Vec3(0.0, 0.15, 0.1))
        same(getattr(mem, f"select_{p}_inside")(box), getattr(st, f"select_{p}_inside")(box))
        same(random_sel(mem, kind, 5), random_sel(st, kind, 5))
        assert getattr(mem, f"empty_{kind}_selection")().n_selected() == 0
    assert mem.select_all_vertices().n_selected() == st.n_vertices() == 35947
    assert mem.select_all_halfedges().n_selected() == 2 * 104288
    assert st.select_boundary_edges().n_selected() == 223


def test_where_is_the_vectorized_by_expr(meshes):
    for mesh in meshes:
        a = mesh.select_vertices_where(lambda P: np.linalg.norm(P, axis=1) < 0.1)
        b = mesh.select_vertices_by_expr(lambda v: mp.distance(mesh.position(v), mp.Vec3(0, 0, 0)) < 0.1)
        assert a == b
        f = mesh.select_faces_where(lambda C: C[:, 1] > 0.1)
        g = mesh.select_faces_by_expr(
            lambda x: sum(mesh.position(v).y for v in mesh.vertices(x)) / 3 > 0.1
        )
        assert f.n_selected() == g.n_selected() > 0
    same(*[m.select_edges_where(lambda M: M[:, 0] < 0) for m in meshes])


def test_where_rejects_a_bad_mask_and_keeps_python_errors(meshes):
    for mesh in meshes:
        with pytest.raises(ValueError, match="boolean array"):
            mesh.select_vertices_where(lambda P: np.ones(3, bool))
        with pytest.raises(ZeroDivisionError):
            mesh.select_vertices_by_expr(lambda v: 1 / 0)


def test_listing3_conversions_every_pair(meshes):
    mem, st = meshes
    for src in KINDS:
        a, b = random_sel(mem, src, 3), random_sel(st, src, 3)
        for dst in KINDS:
            if dst == src:
                continue
            name = f"{src}_to_{dst}_selection"
            for n in (1, 2):
                same(getattr(mem, name)(a, n), getattr(st, name)(b, n))


def test_conversion_parameters_mean_what_the_paper_says():
    mesh = mp.Mesh()
    v = [mesh.add_vertex(mp.Vec3(x, y, 0)) for x, y in [(0, 0), (1, 0), (0, 1), (1, 1)]]
    mesh.add_triangle(v[0], v[1], v[2])
    mesh.add_triangle(v[1], v[3], v[2])
    s = mesh.empty_vertex_selection().select([v[1], v[2]])
    assert mesh.vertex_to_face_selection(s, 1).n_selected() == 2
    assert mesh.vertex_to_face_selection(s, 2).n_selected() == 2
    assert mesh.vertex_to_face_selection(s, 3).n_selected() == 0
    assert mesh.vertex_to_edge_selection(s, 2).n_selected() == 1  # the diagonal
    assert mesh.vertex_to_edge_selection(s).n_selected() == 5
    h = mesh.empty_halfedge_selection().select(mesh.halfedge(mesh.find_edge(v[1], v[2]), 0))
    assert mesh.halfedge_to_edge_selection(h, 1).n_selected() == 1
    assert mesh.halfedge_to_edge_selection(h, 2).n_selected() == 0
    assert mesh.halfedge_to_vertex_selection(h).n_selected() == 2


def test_listing7_selection_methods(meshes):
    mem, st = meshes
    for mesh in meshes:
        s = mesh.empty_vertex_selection()
        vs = list(mesh.vertices())[:10]
        assert s.select(vs) is s
        assert s.n_selected() == 10 and all(s.is_selected(v) for v in vs)
        s.deselect(vs[0])
        assert not s.is_selected(vs[0]) and s.n_selected() == 9
        assert sorted(s.selected()) == sorted(vs[1:])
        with pytest.raises(TypeError):
            s.is_selected(mp.Face(0))
    for kind in KINDS:
        a = getattr(mem, f"select_{PLURAL[kind]}_inside")(mp.Sphere(mp.Vec3(0, 0.12, 0), 0.02))
        b = getattr(st, f"select_{PLURAL[kind]}_inside")(mp.Sphere(mp.Vec3(0, 0.12, 0), 0.02))
        n0 = b.n_selected()
        same(a.grow(mem, 3), b.grow(st, 3))
        assert b.n_selected() > n0
        same(a.shrink(mem, 2), b.shrink(steps=2))
        same(a.flood(), b.flood(st))
    for mesh in meshes:
        a, b = random_sel(mesh, "face", 1), random_sel(mesh, "face", 2)
        u = a.copy().combine(b)
        i = a.copy().intersect(b)
        d = a.copy().subtract(b)
        assert u.n_selected() == a.n_selected() + b.n_selected() - i.n_selected()
        assert d.n_selected() == a.n_selected() - i.n_selected()


@pytest.mark.parametrize("kind", KINDS)
def test_boolean_identities_on_random_selections(meshes, kind):
    for mesh in meshes:
        a, b = random_sel(mesh, kind, 11), random_sel(mesh, kind, 12)
        every = getattr(mesh, f"select_all_{PLURAL[kind]}")().n_selected()
        # De Morgan
        assert a.copy().combine(b).invert() == a.copy().invert().intersect(b.copy().invert())
        assert a.copy().intersect(b).invert() == a.copy().invert().combine(b.copy().invert())
        # invert twice, complement count
        assert a.copy().invert().invert() == a
        assert a.n_selected() + a.copy().invert().n_selected() == every


def test_numpy_masks_round_trip(meshes):
    mem, st = meshes
    m = mem.select_boundary_vertices().to_numpy()
    assert m.dtype == bool and m.shape == (35947,) and m.sum() == 1336
    assert mem.empty_vertex_selection().from_numpy(m) == mem.select_boundary_vertices()
    s = st.select_boundary_faces()
    assert st.empty_face_selection().from_numpy(s.to_numpy()) == s
    assert s.to_numpy(0).shape[0] > 0
    with pytest.raises(ValueError):
        mem.empty_vertex_selection().from_numpy(np.zeros(5, bool))


def test_listing8_small_components_as_printed():
    # three separate pieces: two single triangles and a 2x2 grid of 8 triangles
    mesh = mp.Mesh()

    def tri(x):
        a, b, c = (mesh.add_vertex(mp.Vec3(x + dx, dy, 0)) for dx, dy in [(0, 0), (1, 0), (0, 1)])
        mesh.add_triangle(a, b, c)

    tri(10)
    tri(20)
    g = [[mesh.add_vertex(mp.Vec3(i, j, 0)) for i in range(3)] for j in range(3)]
    for i in range(2):
        for j in range(2):
            mesh.add_triangle(g[j][i], g[j][i + 1], g[j + 1][i + 1])
            mesh.add_triangle(g[j][i], g[j + 1][i + 1], g[j + 1][i])
    min_threshold = 5
    to_delete = mesh.empty_vertex_selection()
    for v in mesh.vertices():
        if to_delete.is_selected(v):
            continue
        s = mesh.empty_vertex_selection()
        s.select(v)
        s.flood()
        if s.n_selected() < min_threshold:
            to_delete.combine(s)
    assert to_delete.n_selected() == 6
    assert to_delete == mesh.select_small_components(min_vertices=min_threshold)
    mesh.delete(to_delete)
    assert (mesh.n_vertices(), mesh.n_faces()) == (9, 8)
    assert mesh.is_valid_topology()


def test_components_and_delete_agree(meshes):
    mem, st = meshes
    ca, cb = mem.connected_components(), st.connected_components()
    assert ca == cb
    assert ca["n_components"] == 1 + 35947 - 34834 and ca["n_faces"][0] == 69451
    ball = mp.Sphere(mp.Vec3(-0.03, 0.1, 0.0), 0.05)
    ra = mem.delete(mem.select_faces_inside(ball))
    rb = st.delete(st.select_faces_inside(ball))
    for k in ("vertices", "faces", "edges", "boundary_edges"):
        assert ra[k] == rb[k]
    assert ra["faces"] < ra["faces_before"]
    same(mem.select_all_faces(), st.select_all_faces())
    same(mem.select_boundary_halfedges(), st.select_boundary_halfedges())
    assert mem.select_boundary_edges().n_selected() == ra["boundary_edges"]
    assert st.n_boundary_edges() == ra["boundary_edges"]


def test_stale_selection_raises(meshes, tmp_path):
    for mesh in meshes:
        s = mesh.select_all_faces()
        t = mesh.select_boundary_faces()
        r = mesh.delete(mesh.select_faces_inside(mp.Sphere(mp.Vec3(-0.03, 0.1, 0.0), 0.05)))
        assert r["faces"] < r["faces_before"]
        calls = [
            lambda: mesh.face_to_vertex_selection(s),
            lambda: s.copy(),
            lambda: s.combine(mesh.select_all_faces()),
            lambda: s.combine(t),  # two stale ones
            lambda: mesh.select_all_faces().subtract(s),
            lambda: s.n_selected(),
            lambda: len(s),
            lambda: s.selected(),
            lambda: list(s),
            lambda: s.invert(),
            lambda: s.select(mp.Face(0)),
            lambda: s.is_selected(mp.Face(0)),
            lambda: s.to_numpy(),
            lambda: s.grow(),
            lambda: s.save(str(tmp_path / "stale.sel")),
            lambda: mesh.delete(s),
            lambda: mesh.n_selected(s),
        ]
        for call in calls:
            with pytest.raises(ValueError, match="before the mesh changed"):
                call()
        assert "stale" in repr(s)
        assert mesh.select_all_faces().n_selected() == r["faces"]  # fresh ones work


def test_delete_commit_reopen(pair, tmp_path):
    import shutil

    store = str(tmp_path / "copy.mps")
    shutil.copytree(pair, store)
    st = mp.open(store, memory="2M")
    r = st.delete(st.select_small_components(min_faces=500))
    assert r["vertices"] == 34834
    st.commit()
    again = mp.open(store)
    assert (again.n_vertices(), again.n_faces()) == (34834, 69451)
    assert again.connected_components()["n_components"] == 1
    out = str(tmp_path / "out.ply")
    again.export(out)
    back = mp.load(out)
    assert (back.n_vertices(), back.n_faces()) == (34834, 69451)


def test_components_of_known_pieces(tmp_path):
    pieces, n = 6, 12
    pts, tris = [], []
    for p in range(pieces):
        base = len(pts)
        pts += [(p * 3.0 + i / n, j / n, 0.0) for j in range(n + 1) for i in range(n + 1)]
        for j in range(n):
            for i in range(n):
                a = base + j * (n + 1) + i
                tris += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    mesh = mp.triangle_mesh(np.array(pts), np.array(tris))
    f = str(tmp_path / "pieces.ply")
    mesh.save(f)
    store = str(tmp_path / "pieces.mps")
    mp.import_mesh(f, store, chunk_faces=100)
    st = mp.open(store, memory="1M")
    assert st.n_chunks() > pieces
    for m in (mesh, st):
        c = m.connected_components()
        assert c["n_components"] == pieces
        assert c["n_faces"] == [2 * n * n] * pieces
        assert c["n_vertices"] == [(n + 1) ** 2] * pieces
    one = st.empty_vertex_selection().select(next(iter(st.vertices())))
    assert one.flood().n_selected() == (n + 1) ** 2


def test_open_dispatches_and_names_bad_paths(tmp_path):
    if os.path.exists(BUNNY):
        assert isinstance(mp.open(BUNNY), mp.Mesh)
    with pytest.raises(ValueError, match="not a MeshPipe store"):
        mp.open(str(tmp_path))
    with pytest.raises(OSError):
        mp.open(str(tmp_path / "missing.ply"))


def test_listing4_5_properties_on_a_store(pair, tmp_path):
    import shutil

    store = str(tmp_path / "props.mps")
    shutil.copytree(pair, store)
    mesh = mp.open(store, memory="1536K")
    # Listing 5 as printed, on a store
    prop = mesh.add_edge_vec3_property("my_prop")
    e = next(iter(mesh.select_boundary_edges()))
    prop[e] = mp.Vec3(1.0, 1.0, 1.0)
    assert prop[e] == mp.Vec3(1, 1, 1)
    assert mesh.has_edge_vec3_property("my_prop") and not mesh.has_edge_float_property("my_prop")
    with pytest.raises(ValueError, match="exists"):
        mesh.add_edge_vec3_property("my_prop")
    # per-vertex values through one array, then through the file written by export
    q = mesh.add_vertex_float_property("height", -1.0)
    assert set(q.to_numpy().tolist()) == {-1.0}
    ys = np.array([mesh.position(v).y for v in mesh.vertices()])
    q.from_numpy(ys)
    assert np.allclose(q.to_numpy(), ys.astype(np.float32))
    # per chunk: read-only views, writes through set_array keep seam copies equal
    c = mesh.n_chunks() // 2
    view = q.array(c)
    assert not view.flags.writeable
    q.set_array(c, np.asarray(view) * 0 + 7.0)
    # the chunk's own vertices take 7; copies of vertices owned elsewhere keep their owner's
    after = q.array(c)
    assert 0.5 < np.mean(after == 7.0) < 1.0
    for v in list(mesh.vertices())[:50]:
        assert q[v] in (7.0, np.float32(mesh.position(v).y))
    mesh.commit()
    out = str(tmp_path / "props.ply")
    mp.open(store).export(out)
    back = mp.load(out)
    h = back.get_vertex_float_property("height")
    assert h is not None
    vals = h.array()
    ys_back = back.points()[:, 1]
    # every vertex carries 7 (the rewritten chunk, seam copies included) or its own height
    ok = np.isclose(vals, 7.0) | np.isclose(vals, ys_back.astype(np.float32))
    assert ok.all() and np.isclose(vals, 7.0).sum() > 0
    assert mp.open(store).remove_vertex_float_property("height")


def test_meshpipe_run_executes_a_pipeline_script(tmp_path):
    import shutil
    import subprocess

    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    if not exe or not os.path.exists(BUNNY):
        pytest.skip("no meshpipe executable or no bunny")
    script = tmp_path / "pipe.py"
    script.write_text(
        "import sys, meshpipe as mp\n"
        "mesh = mp.open(sys.argv[1])\n"
        "mesh.delete(mesh.select_small_components(min_faces=int(sys.argv[2])))\n"
        "print(mesh.n_vertices(), mesh.n_faces())\n"
    )
    r = subprocess.run([exe, "run", "--memory", "64M", str(script), BUNNY, "500"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["34834", "69451"]
    r = subprocess.run([exe, "run", str(tmp_path / "missing.py")], capture_output=True, text=True)
    assert r.returncode == 1 and "missing.py" in r.stderr


def test_selections_saved_in_the_store_and_in_files(pair, tmp_path):
    import shutil

    store = str(tmp_path / "saved.mps")
    shutil.copytree(pair, store)
    mesh = mp.open(store, memory="2M")
    lasso = mesh.select_faces_inside(mp.Sphere(mp.Vec3(-0.03, 0.1, 0.0), 0.05))
    rim = mesh.select_boundary_vertices()
    mesh.save_selection(lasso, "lasso 1")
    mesh.save_selection(rim, "rim")
    assert sorted(mesh.saved_selections()) == ["lasso 1", "rim"]
    mesh.commit()
    again = mp.open(store)
    back = again.load_selection("lasso 1")
    assert isinstance(back, mp.FaceSelection) and back.n_selected() == lasso.n_selected()
    assert keys(back) == keys(lasso)
    assert again.load_selection("rim").n_selected() == rim.n_selected()
    with pytest.raises(OSError):
        again.load_selection("nope")
    # a damaged file is named
    entry = [s for s in __import__("json").load(open(os.path.join(store, "manifest.json")))["selections"]
             if s["name"] == "rim"][0]
    path = os.path.join(store, entry["file"])
    data = bytearray(open(path, "rb").read())
    data[-1] ^= 0xFF
    open(path, "wb").write(bytes(data))
    with pytest.raises(mp.FormatError, match="selection 'rim'"):
        mp.open(store).load_selection("rim")
    # files, for in-memory meshes; a selection of another mesh is refused
    mem = mp.load(BUNNY)
    f = str(tmp_path / "rim.sel")
    mem.select_boundary_vertices().save(f)
    assert mem.load_selection(f) == mem.select_boundary_vertices()
    other = mp.Mesh()
    other.add_vertex(mp.Vec3(0, 0, 0))
    with pytest.raises(ValueError, match="another mesh"):
        other.load_selection(f)
    open(f, "wb").write(b"junk")
    with pytest.raises(mp.FormatError, match="rim.sel"):
        mem.load_selection(f)
    # saved selections survive garbage collection of old generations; removal is staged
    assert again.remove_selection("lasso 1") and not again.remove_selection("lasso 1")
    again.commit()
    assert mp.open(store).saved_selections() == ["rim"]
