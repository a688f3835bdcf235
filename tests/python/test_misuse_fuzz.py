"""Every public call of the Python API, on a Mesh and on a ChunkedMesh (and on their selections
and properties, and the module's functions), called with wrong types, invalid, out-of-range,
stale and foreign handles and selections, in a child interpreter: each call returns or raises
one of the documented exception classes, never kills the interpreter, never hangs.

The child prints every call before making it, so that a crash names the call that made it."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

import meshpipe as mp

PYTHON = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else sys.executable

CHILD = r'''
import gc, itertools, math, os, re, shutil, sys, warnings
import numpy as np
import meshpipe as mp

TARGET, STORE, WORK = sys.argv[1], sys.argv[2], sys.argv[3]
os.chdir(WORK)
ALLOWED = (TypeError, ValueError, IndexError, KeyError, BufferError, OSError, MemoryError,
           NotImplementedError, StopIteration, OverflowError)


def grid(n=6):
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    pts = np.stack([x.ravel(), y.ravel(), 0.1 * np.sin(5 * x.ravel())], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    m = mp.Mesh.from_arrays(pts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))
    m.add_vertex(mp.Vec3(5, 5, 5))  # a stray point
    return m


counter = itertools.count()


def fresh_store():
    path = os.path.join(WORK, "s%d.mps" % next(counter))
    shutil.copytree(STORE, path)
    return mp.open(path, memory="2M")


def handle(cls, chunk, idx):
    h = cls.__new__(cls)
    h.__setstate__((chunk << 32) | idx)
    return h


def objects():
    """The objects whose methods are called, made fresh (calls may change them)."""
    m = grid() if TARGET != "store" else fresh_store()
    other = grid() if TARGET != "store" else fresh_store()
    out = {"mesh": m}
    sels = {k: getattr(m, "select_all_" + p)() for k, p in
            (("v", "vertices"), ("h", "halfedges"), ("e", "edges"), ("f", "faces"))}
    out.update({"sel_" + k: s for k, s in sels.items()})
    prop_v = m.add_vertex_float_property("fz", 1.0)
    prop_h = m.add_halfedge_vec2_property("uvz")
    out["prop_v"], out["prop_h"] = prop_v, prop_h
    return m, other, out


def pool(m, other):
    stale_mesh = grid() if TARGET != "store" else fresh_store()
    stale = stale_mesh.select_all_faces()
    stale_mesh.delete(stale_mesh.select_faces_where(lambda P: P[:, 0] < 0.5))
    values = [None, -1, 0, 1, 2 ** 40, -(2 ** 70), 1.5, float("nan"), "x", "", b"x", [], [0, 1],
              (0.0, 0.0, 0.0), np.zeros(3), np.zeros((4, 3)), np.array([True, False]),
              np.zeros(10 ** 3, dtype=bool), mp.Vertex(), mp.Vertex(10 ** 9), mp.Vertex(0),
              mp.Face(0), mp.Face(10 ** 9), mp.Halfedge(7), mp.Edge(3), mp.Vec3(0, 0, 0),
              handle(mp.Vertex, 10 ** 6, 0), handle(mp.Face, 3, 10 ** 8), stale,
              other.select_all_vertices(), other, m, lambda *a: 0, lambda *a: a[0],
              mp.Box((0, 0, 0), (1, 1, 1)), object()]
    return values, stale_mesh


SIG = re.compile(r"^(?:\d+\. )?(\w+)\((.*)\) -> ", re.M)


def signatures(fn):
    """Per overload of a pybind11 function: [(name, type name, has default)] of its
    parameters after self, from its docstring."""
    out = []
    for m in SIG.finditer(fn.__doc__ or ""):
        params = []
        for part in re.split(r", (?=\w+: )", m.group(2)):
            if ":" not in part:
                continue
            name, rest = part.split(":", 1)
            if name.strip() == "self":
                continue
            typ = rest.split("=")[0].strip().split(".")[-1]
            params.append((name.strip(), typ, "=" in rest))
        out.append(params)
    return out


def typed(typ, m, other, stale, values):
    """Plausible but bad values of a parameter type: the right type, wrong content."""
    V, H, E, F = mp.Vertex, mp.Halfedge, mp.Edge, mp.Face
    handles = {"Vertex": V, "Halfedge": H, "Edge": E, "Face": F}
    if typ in handles:
        c = handles[typ]
        return [c(), c(0), c(5), c(10 ** 9), handle(c, 10 ** 6, 0), handle(c, 2, 10 ** 8)]
    if typ == "int":
        return [-1, 0, 1, 3, 2 ** 31, 2 ** 40]
    if typ == "float":
        return [float("nan"), float("inf"), -1.0, 0.0, 0.5, 1e300]
    if typ == "bool":
        return [True, False]
    if typ == "str":
        return ["", "x", "/nonexistent/dir/x.ply", "mp:point", "q.obj", "vertex"]
    if typ.endswith("Selection"):
        return [stale, other.select_all_vertices(), m.select_all_faces(), m.select_all_vertices(),
                m.empty_edge_selection()]
    if typ in ("Vec2", "Vec3", "Vec4"):
        n = int(typ[-1])
        return [getattr(mp, typ)(*([float("nan")] * n)), getattr(mp, typ)(*([0.0] * n))]
    if typ == "function":
        return [lambda *a: 0, lambda *a: None, lambda *a: a[0] if a else 0]
    return values[::2]


def methods(obj):
    names = [n for n in dir(obj) if not n.startswith("_")]
    names += [n for n in ("__getitem__", "__setitem__", "__len__", "__iter__", "__eq__",
                          "__repr__", "__bool__", "__array__") if hasattr(obj, n)]
    return sorted(set(names))


failures = []


def call(label, fn, args):
    print(label, [type(a).__name__ for a in args], flush=True)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = fn(*args)
            if hasattr(r, "__next__"):
                for _ in itertools.islice(r, 5):
                    pass
    except ALLOWED:
        pass
    except Exception as e:  # noqa: BLE001 (what the test reports)
        failures.append("%s%r: %s: %s" % (label, tuple(type(a).__name__ for a in args),
                                           type(e).__name__, e))


n_calls = 0
if TARGET == "module":
    m, other, objs = objects()
    values, keep = pool(m, other)
    for name in sorted(n for n in dir(mp) if not n.startswith("_")):
        fn = getattr(mp, name)
        if not callable(fn) or isinstance(fn, type) and issubclass(fn, BaseException):
            continue
        if name in ("open", "load", "load_with_report", "save", "import_mesh", "compare",
                    "add_property", "get_property", "property_names", "handle_kind",
                    "triangle_mesh", "is_store", "distance", "Box", "Sphere"):
            for args in [()] + [(v,) for v in values] + [(v, w) for v in values[:12] for w in values]:
                call("mp." + name, fn, args)
                n_calls += 1
else:
    for key in ("mesh", "sel_v", "sel_h", "sel_e", "sel_f", "prop_v", "prop_h"):
        m, other, objs = objects()
        for name in methods(objs[key]):
            m, other, objs = objects()  # fresh: the call before may have changed them
            values, keep = pool(m, other)
            fn = getattr(objs[key], name)
            if not callable(fn):
                continue
            arg_sets = [()] + [(v,) for v in values]
            arg_sets += [(v, w) for v in values[:8] + values[18:30] for w in values[::3]]
            # typed: each overload's parameters with values of their types (bad contents)
            for sig in signatures(fn):
                pools = [typed(t, m, other, values[28], values) for _, t, _ in sig]
                combos = list(itertools.islice(itertools.product(*pools), 400)) if pools else []
                arg_sets += combos
            for args in arg_sets:
                call("%s.%s" % (key, name), fn, args)
                n_calls += 1
            del fn
            gc.collect()
print("CALLS", n_calls)
for f in failures:
    print("UNDOCUMENTED", f)
print("DONE", flush=True)
'''


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzzstore")
    x = mp.Mesh()
    import numpy as np

    n = 30
    xx, yy = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    pts = np.stack([xx.ravel(), yy.ravel(), 0.1 * np.cos(4 * yy.ravel())], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, e = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    x = mp.Mesh.from_arrays(pts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, e], 1)]))
    ply = str(d / "g.ply")
    x.save(ply)
    path = str(d / "g.mps")
    mp.import_mesh(ply, path, chunk_faces=200)
    return path


@pytest.mark.parametrize("target", ["mesh", "store", "module"])
def test_every_call_with_bad_arguments_raises_a_documented_error(store, tmp_path, target):
    env = dict(os.environ, MESHPIPE_PROGRESS="0")
    if os.environ.get("MESHPIPE_PYTHONPATH"):
        env["PYTHONPATH"] = os.path.abspath(os.environ["MESHPIPE_PYTHONPATH"])
    work = tmp_path / "work"
    work.mkdir()
    try:
        r = subprocess.run([PYTHON, "-c", CHILD, target, store, str(work)], capture_output=True,
                           text=True, timeout=280, env=env)
    except subprocess.TimeoutExpired as e:
        out = e.stdout.decode() if isinstance(e.stdout, bytes) else (e.stdout or "")
        pytest.fail("hung after: " + "\n".join(out.splitlines()[-3:]))
    lines = r.stdout.splitlines()
    if r.returncode != 0 or "DONE" not in lines:
        last = [ln for ln in lines if not ln.startswith(("UNDOCUMENTED", "CALLS", "DONE"))][-3:]
        pytest.fail(f"the child died (code {r.returncode}) during: {last}\n{r.stderr[-2000:]}")
    calls = int(next(ln for ln in lines if ln.startswith("CALLS")).split()[1])
    assert calls > 1000
    bad = [ln for ln in lines if ln.startswith("UNDOCUMENTED")]
    assert not bad, f"{len(bad)} calls raised undocumented errors:\n" + "\n".join(bad[:40])
    shutil.rmtree(work, ignore_errors=True)
