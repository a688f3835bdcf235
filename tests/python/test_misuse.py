"""Misuse from Python never kills the interpreter, never hangs and never answers with stale data:
bad, invalid, stale and foreign handles and selections, wrong types, calls from inside a
callback, numpy views outliving growth, on a Mesh and on a store. Everything that could crash
runs in a child interpreter, so that a crash fails the test instead of ending the run."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import meshpipe as mp

PYTHON = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else sys.executable


def child(code, timeout=120, cwd=None):
    """Run `code` in a fresh interpreter that imports only meshpipe (and what `code` imports);
    fail on a signal, a timeout or a non-zero exit, showing what it printed."""
    env = dict(os.environ)
    path = os.environ.get("MESHPIPE_PYTHONPATH")
    if path:
        env["PYTHONPATH"] = os.path.abspath(path)
    env["MESHPIPE_PROGRESS"] = "0"
    try:
        r = subprocess.run([PYTHON, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                           timeout=timeout, env=env, cwd=cwd)
    except subprocess.TimeoutExpired as e:
        out = (e.stdout or b"").decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        pytest.fail(f"the child hung (>{timeout} s); its last lines:\n{out[-2000:]}")
    if r.returncode != 0:
        how = f"signal {-r.returncode}" if r.returncode < 0 else f"exit {r.returncode}"
        pytest.fail(f"the child ended with {how}:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    return r.stdout


def wavy_grid(n, stray=0):
    """An n x n grid of quads split into triangles, on a wavy surface, with `stray` vertices
    no face uses."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    z = 0.05 * np.sin(6 * x) * np.cos(5 * y)
    pts = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    idx = np.arange((n + 1) * (n + 1)).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    if stray:
        pts = np.concatenate([pts, np.random.default_rng(1).random((stray, 3)) + [0, 0, 1]])
    return mp.Mesh.from_arrays(pts, tris)


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A 20 000-face store of 2 048-face chunks, with 50 vertices no face uses."""
    d = tmp_path_factory.mktemp("misuse")
    ply = str(d / "grid.ply")
    wavy_grid(100, stray=50).save(ply)
    path = str(d / "grid.mps")
    r = mp.import_mesh(ply, path, memory="32M", chunk_faces=2048)
    assert r["chunks"] >= 8
    return path


@pytest.fixture
def store_copy(store, tmp_path):
    import shutil

    path = str(tmp_path / "copy.mps")
    shutil.copytree(store, path)
    return path


# ---------------------------------------------------------------- handles


def test_store_handles_out_of_range_raise_index_error(store):
    out = child(f"""
        import meshpipe as mp
        m = mp.open({store!r}, memory="1M")
        n0 = len(m.select_all_vertices().to_numpy(chunk=0))
        f0 = len(m.select_all_faces().to_numpy(chunk=0))
        def handle(cls, chunk, idx):
            h = cls.__new__(cls)
            h.__setstate__((chunk << 32) | idx)
            return h
        V, H, E, F = mp.Vertex, mp.Halfedge, mp.Edge, mp.Face
        bad = {{
            V: [V(10**9), V(n0), V(n0 + 1000), V(), V(-1), handle(V, 10**6, 0), handle(V, 3, 10**8)],
            H: [H(10**9), H(), handle(H, 10**6, 0), handle(H, 2, 10**8)],
            E: [E(10**9), E(), handle(E, 10**6, 1)],
            F: [F(10**9), F(f0), F(), handle(F, 10**6, 0)],
        }}
        calls = {{
            V: ["position", "global_id", "halfedge", "vertices", "faces", "is_boundary"],
            H: ["next_halfedge", "prev_halfedge", "opposite_halfedge", "to_vertex",
                "from_vertex", "face", "edge", "is_boundary"],
            E: ["halfedge"],
            F: ["halfedge", "vertices", "is_boundary"],
        }}
        n = 0
        for cls, names in calls.items():
            for name in names:
                for h in bad[cls]:
                    try:
                        getattr(m, name)(h)
                    except IndexError:
                        n += 1
                    else:
                        raise SystemExit(f"{{name}}({{h!r}}) did not raise IndexError")
        # a vertex no face uses has no halfedge: the invalid handle, refused where it is used
        stray = [v for v in m.vertices() if m.halfedge(v) == mp.Halfedge()]
        assert len(stray) == 50, len(stray)
        for v in stray:
            try:
                m.to_vertex(m.halfedge(v))
            except IndexError as e:
                assert "invalid" in str(e), e
            else:
                raise SystemExit("to_vertex(invalid) did not raise")
        print("OK", n)
    """)
    assert out.startswith("OK")


@pytest.mark.parametrize("memory", ["1M", "256M"])
def test_store_handles_after_delete(store_copy, memory):
    out = child(f"""
        import meshpipe as mp
        m = mp.open({store_copy!r}, memory={memory!r})
        vs = list(m.vertices())
        it = m.faces()
        next(it)
        m.delete(m.select_all_faces())
        assert m.n_faces() == 0 and m.n_vertices() == 50  # the vertices no face used
        # A handle names an index: after the deletion renumbered the chunks, one beyond a
        # chunk raises, one within names the element that has that index now (never memory
        # that was freed, never the old position).
        now = {{v: m.position(v) for v in m.vertices()}}
        raised = 0
        for v in vs:
            try:
                p = m.position(v)
            except IndexError:
                raised += 1
            else:
                assert p == now[v], (v, p)
        assert raised >= len(vs) - 10 * len(now), (raised, len(vs), len(now))
        try:
            next(it)
        except ValueError as e:
            assert "iterator" in str(e)
        else:
            raise SystemExit("a stale face iterator kept yielding")
        assert list(m.faces()) == []
        print("OK")
    """)
    assert "OK" in out


def test_in_memory_handles_out_of_range():
    m = wavy_grid(4)
    for call in (lambda: m.position(mp.Vertex(10**9)), lambda: m.position(mp.Vertex()),
                 lambda: m.next_halfedge(mp.Halfedge(10**6)), lambda: m.vertices(mp.Face(999))):
        with pytest.raises(IndexError):
            call()


# ---------------------------------------------------------------- operations inside callbacks


def test_reentrant_calls_are_refused(store_copy):
    out = child(f"""
        import meshpipe as mp
        m = mp.open({store_copy!r}, memory="4M")
        errors = []
        def pred(P):
            for call in (lambda: mp.MeshSimplification.simplify(m, ratio=0.5),
                         lambda: m.delete(m.select_all_faces()),
                         lambda: m.commit(),
                         lambda: m.add_vertex_float_property("q")):
                try:
                    call()
                except ValueError as e:
                    errors.append(str(e))
            return P[:, 0] > 0.5
        s = m.select_faces_where(pred)
        assert len(errors) == 4 * m.n_chunks(), errors[:3]
        assert all("in use by select_where" in e for e in errors), errors[:3]
        # reading the mesh from the callback is fine
        seen = []
        m.select_vertices_where(lambda P: (seen.append(m.position(next(iter(m.vertices())))),
                                           P[:, 0] > 0)[1])
        assert len(seen) == m.n_chunks()
        n = s.n_selected()
        # and once the call returned, the mesh is free again
        r = mp.MeshSimplification.simplify(m, ratio=0.5)
        assert r["faces_after"] < r["faces_before"]
        print("OK", n)
    """)
    assert out.startswith("OK")


def test_reentrant_calls_in_memory():
    m = wavy_grid(10)
    errors = []

    def expr(f):
        for call in (lambda: m.delete_face(f), lambda: m.add_vertex(mp.Vec3(0, 0, 0)),
                     lambda: mp.MeshSimplification.simplify(m, ratio=0.5),
                     lambda: m.garbage_collection()):
            try:
                call()
            except ValueError as e:
                errors.append(str(e))
        return f.idx() % 2 == 0

    s = m.select_faces_by_expr(expr)
    assert s.n_selected() == m.n_faces() // 2
    assert len(errors) >= 3 * m.n_faces() and all("in use by select_by_expr" in e for e in errors)
    assert m.is_valid_topology()


# ---------------------------------------------------------------- numpy views


def test_views_block_growth():
    m = wavy_grid(4)
    P = m.points()
    q = m.add_vertex_float_property("q", 1.0)
    Q = q.array()
    for call in (lambda: m.add_vertex(mp.Vec3(0, 0, 0)), lambda: m.reserve(1000, 1000, 1000),
                 lambda: m.clear(), lambda: mp.MeshSimplification.simplify(m, ratio=0.5),
                 lambda: m.delete(m.select_all_faces())):
        with pytest.raises(BufferError, match="numpy views"):
            call()
    del P
    with pytest.raises(BufferError, match="'q'"):
        m.add_vertex(mp.Vec3(0, 0, 0))
    tail = Q[:3]  # a slice keeps the view's buffer, so it counts too
    del Q
    with pytest.raises(BufferError):
        m.add_vertex(mp.Vec3(0, 0, 0))
    del tail
    vs = [m.add_vertex(mp.Vec3(i, 0, 0)) for i in range(100000)]
    P = m.points()
    P[:] = 0.0  # the view made after the growth is the array itself
    assert m.position(vs[-1]) == mp.Vec3(0, 0, 0)
    assert q[vs[-1]] == 1.0


def test_views_of_the_issue_do_not_corrupt_the_heap():
    out = child("""
        import meshpipe as mp
        m = mp.Mesh()
        for i in range(10):
            m.add_vertex(mp.Vec3(i, 0, 0))
        P = m.points()
        try:
            [m.add_vertex(mp.Vec3(0, 0, 0)) for _ in range(100000)]
        except BufferError:
            pass
        P[:] = 0
        del P
        [m.add_vertex(mp.Vec3(0, 0, 0)) for _ in range(100000)]
        m.points()[:] = 1
        print("OK", m.n_vertices())
    """)
    assert out.startswith("OK 100010")


# ---------------------------------------------------------------- types and messages


def test_wrong_types_raise_type_error(store):
    st = mp.open(store, memory="8M")
    for mesh in (wavy_grid(6), st):
        sel = mesh.select_all_vertices()
        for call in (lambda: sel.grow(mesh="x"), lambda: sel.to_numpy(-1),
                     lambda: mp.MeshSimplification.simplify("notamesh"),
                     lambda: mp.MeshSimplification.simplify(mesh, selection="x"),
                     lambda: mesh.select_vertices_where(lambda P: P[:, 0]),  # floats, not a mask
                     lambda: mesh.select_vertices_where(lambda P: (P[:, 0] > 0).astype(int)),
                     lambda: sel.from_numpy(np.zeros(len(sel.to_numpy()))),
                     lambda: mesh.select_vertices_inside("box"),
                     lambda: mp.compare(mesh, "x")):
            with pytest.raises(TypeError):
                call()
    fp = st.add_face_float_property("w")
    with pytest.raises(TypeError):
        fp[mp.Edge(0)] = 5.0


def test_messages_for_missing_stores_and_property_names(store, tmp_path):
    with pytest.raises(FileNotFoundError, match="no such store"):
        mp.open(str(tmp_path / "missing.mps"))
    with pytest.raises(FileNotFoundError, match="no such file"):
        mp.open(str(tmp_path / "missing.ply"))
    st = mp.open(store)
    assert mp.property_names(st) == {"vertex": [], "halfedge": [], "edge": [], "face": []}
    st.add_vertex_int_property("label")
    assert mp.property_names(st)["vertex"] == ["label"]
    assert st.remove_vertex_int_property("label") and mp.property_names(st)["vertex"] == []


def test_foreign_selections_are_refused(store):
    a, b = mp.open(store), mp.open(store)
    s = a.select_all_vertices()
    for call in (lambda: b.vertex_to_face_selection(s), lambda: b.delete(s),
                 lambda: b.select_all_vertices().combine(s), lambda: s.grow(b),
                 lambda: mp.MeshSimplification.simplify(b, selection=s)):
        with pytest.raises(ValueError, match="another mesh|different meshes"):
            call()
    m1, m2 = wavy_grid(3), wavy_grid(3)
    with pytest.raises(ValueError):
        m2.vertex_to_face_selection(m1.select_all_vertices())


# ---------------------------------------------------------------- no hang without numpy


def test_every_chunk_parallel_call_without_numpy_imported(store_copy):
    """The first numpy array of a call made on a TBB worker once deadlocked the interpreter
    when the script had not imported numpy itself."""
    out = child(f"""
        import sys
        import meshpipe as mp
        m = mp.open({store_copy!r}, memory="2M")
        for kind in ("vertices", "halfedges", "edges", "faces"):
            s = getattr(m, "select_" + kind + "_where")(lambda P: P[:, 0] > 0.5)
            assert 0 < s.n_selected(), kind
            getattr(m, "select_" + kind + "_inside")(mp.Box((0, 0, -1), (0.5, 0.5, 1)))
            getattr(m, "select_boundary_" + kind)()
        v = m.select_vertices_where(lambda P: P[:, 1] < 0.2)
        f = m.vertex_to_face_selection(v)
        f.copy().grow(3).shrink(2)
        m.connected_components(vertex_property="comp")
        m.select_small_components(min_faces=10)
        m.select_faces_by_expr(lambda x: x.idx() % 7 == 0)
        mp.compare(m, m, samples=1000)
        m.delete(f)
        mp.MeshSimplification.simplify(m, ratio=0.5)
        m.commit()
        print("OK")
    """, timeout=120)
    assert "OK" in out


def test_grow_and_shrink_stop_at_the_fixpoint(store):
    out = child(f"""
        import meshpipe as mp
        m = mp.open({store!r}, memory="4M")
        s = m.select_vertices_where(lambda P: P[:, 0] < 0.1)
        strays = m.select_vertices_where(lambda P: (P[:, 0] < 0.1) & (P[:, 2] > 0.5)).n_selected()
        g = s.copy().grow(steps=10**6)
        assert g.n_selected() == 101 * 101 + strays, g  # the grid and the strays it had
        assert s.copy().shrink(steps=10**6).n_selected() == strays  # nothing around them
        mem = mp.load({store!r}.replace(".mps", ".ply"))
        t = mem.select_vertices_where(lambda P: P[:, 0] < 0.1)
        assert t.grow(steps=10**6).n_selected() == 101 * 101 + strays
        print("OK")
    """, timeout=60)
    assert "OK" in out
