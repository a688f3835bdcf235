"""Tests of the meshpipe Python API: the paper's listings, Vec/handle classes, traversal,
properties for every kind x type, numpy views, deletion, exceptions and file I/O."""

import copy
import gc
import itertools
import os
import pickle
import threading

import numpy as np
import pytest

import meshpipe
from meshpipe import (BBox, Edge, Face, FormatError, Halfedge, Mesh, TopologyError, Vec2, Vec3,
                      Vec4, Vertex, distance)

REPO_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BUNNY = os.path.join(REPO_ROOT, "..", "shared", "data", "bunny.obj")
needs_bunny = pytest.mark.skipif(not os.path.exists(BUNNY), reason="shared/data/bunny.obj absent")

KINDS = {"vertex": Vertex, "halfedge": Halfedge, "edge": Edge, "face": Face}
# type name -> (default value, another value, numpy dtype, components)
TYPES = {
    "int": (7, -3, np.int32, 1),
    "float": (0.5, 2.25, np.float32, 1),
    "double": (0.1, 1.0 / 3.0, np.float64, 1),
    "vec2": (Vec2(1.0, 2.0), Vec2(-3.0, 0.25), np.float64, 2),
    "vec3": (Vec3(1.0, 2.0, 3.0), Vec3(-1.5, 0.0, 4.0), np.float64, 3),
    "vec4": (Vec4(1.0, 2.0, 3.0, 4.0), Vec4(0.0, -1.0, 0.5, 8.0), np.float64, 4),
}


def tetrahedron():
    """v0 origin, v1/v2/v3 on the x/y/z axes; four outward counter-clockwise faces."""
    mesh = Mesh()
    v = [mesh.add_vertex(p) for p in [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]]
    f = [mesh.add_triangle(v[0], v[2], v[1]),
         mesh.add_triangle(v[0], v[1], v[3]),
         mesh.add_triangle(v[1], v[2], v[3]),
         mesh.add_triangle(v[0], v[3], v[2])]
    return mesh, v, f


def grid(n=4):
    """An n x n grid of unit squares, each split into two triangles."""
    pts = [(x, y, 0.0) for y in range(n + 1) for x in range(n + 1)]
    tris = []
    for y in range(n):
        for x in range(n):
            a = y * (n + 1) + x
            b, c, d = a + 1, a + n + 2, a + n + 1
            tris += [(a, b, c), (a, c, d)]
    return Mesh.from_arrays(np.array(pts), np.array(tris))


# ---------------------------------------------------------------- the paper's listings

def test_listing6_generation_exactly_as_printed():
    mesh = Mesh()
    v0 = mesh.add_vertex(Vec3(0.0, 0.0, 0.0))
    v1 = mesh.add_vertex(Vec3(1.0, 0.0, 1.0))
    v2 = mesh.add_vertex(Vec3(0.0, 1.0, 0.0))
    mesh.add_triangle(v0, v1, v2)
    assert mesh.n_vertices() == 3
    assert mesh.n_edges() == 3
    assert mesh.n_halfedges() == 6
    assert mesh.n_faces() == 1
    assert mesh.position(v1) == Vec3(1.0, 0.0, 1.0)
    assert all(mesh.is_boundary(v) for v in (v0, v1, v2))
    assert distance(mesh.position(v0), mesh.position(v1)) == pytest.approx(2 ** 0.5)
    assert mesh.check_topology() == []
    assert mesh.build_report is None  # only meshes read from files or arrays carry one


def test_listing6_add_quad_and_add_face():
    mesh = Mesh()
    v = [mesh.add_vertex(Vec3(x, y, 0.0)) for x, y in [(0, 0), (1, 0), (1, 1), (0, 1), (2, 0.5)]]
    q = mesh.add_quad(v[0], v[1], v[2], v[3])
    f = mesh.add_face([v[1], v[4], v[2]])
    assert mesh.valence(q) == 4 and mesh.valence(f) == 3
    assert list(mesh.vertices(q)) == v[:4]
    assert list(mesh.vertices(f)) == [v[1], v[4], v[2]]
    assert not mesh.is_triangle_mesh()
    assert mesh.is_valid_topology()


def test_listing1_traversal_on_tetrahedron():
    mesh, (v0, v1, v2, v3), (f0, f1, f2, f3) = tetrahedron()
    assert (mesh.n_vertices(), mesh.n_edges(), mesh.n_halfedges(), mesh.n_faces()) == (4, 6, 12, 4)
    H = Halfedge
    # New edges are numbered in creation order; edge e's halfedge 2e runs the way the face that
    # created it goes, 2e+1 the other way.
    ends = {0: (v0, v2), 2: (v2, v1), 4: (v1, v0), 6: (v1, v3), 8: (v3, v0), 10: (v2, v3)}
    for i, (a, b) in ends.items():
        assert (mesh.from_vertex(H(i)), mesh.to_vertex(H(i))) == (a, b)
        assert (mesh.from_vertex(H(i + 1)), mesh.to_vertex(H(i + 1))) == (b, a)
        assert mesh.opposite_halfedge(H(i)) == H(i + 1)
        assert mesh.opposite_halfedge(H(i + 1)) == H(i)
        assert mesh.edge(H(i)) == Edge(i // 2) == mesh.edge(H(i + 1))
        assert mesh.halfedge(Edge(i // 2), 0) == H(i)
        assert mesh.halfedge(Edge(i // 2), 1) == H(i + 1)
        assert mesh.vertex(Edge(i // 2), 0) == b and mesh.vertex(Edge(i // 2), 1) == a
        assert mesh.find_halfedge(a, b) == H(i)
        assert mesh.find_edge(b, a) == Edge(i // 2)
    # Face loops (next/prev) and the face of each halfedge.
    loops = {f0: [0, 2, 4], f1: [5, 6, 8], f2: [3, 10, 7], f3: [9, 11, 1]}
    for f, loop in loops.items():
        for a, b in zip(loop, loop[1:] + loop[:1]):
            assert mesh.next_halfedge(H(a)) == H(b)
            assert mesh.prev_halfedge(H(b)) == H(a)
            assert mesh.face(H(a)) == f
        # halfedge(face) points to the face's first vertex.
        assert mesh.halfedge(f) == H(loop[-1])
        assert list(mesh.halfedges(f)) == [H(loop[-1])] + [H(h) for h in loop[:-1]]
    assert mesh.halfedge(f1) == H(8) and mesh.to_vertex(mesh.halfedge(f1)) == v0
    # vertices(face) in the order given to add_triangle.
    assert list(mesh.vertices(f0)) == [v0, v2, v1]
    assert list(mesh.vertices(f1)) == [v0, v1, v3]
    assert list(mesh.vertices(f2)) == [v1, v2, v3]
    assert list(mesh.vertices(f3)) == [v0, v3, v2]
    # Rotations about from_vertex(h).
    assert mesh.cw_rotated_halfedge(H(0)) == H(9)
    assert mesh.ccw_rotated_halfedge(H(0)) == H(5)
    for h in mesh.halfedges():
        assert mesh.ccw_rotated_halfedge(mesh.cw_rotated_halfedge(h)) == h
    # One-rings: every vertex sees the three others, clockwise.
    everyone = {v0, v1, v2, v3}
    for v in everyone:
        h = mesh.halfedge(v)
        assert mesh.from_vertex(h) == v
        ring = list(mesh.vertices(v))
        assert len(ring) == 3 and set(ring) == everyone - {v}
        assert [mesh.to_vertex(x) for x in mesh.halfedges(v)] == ring
        assert mesh.valence(v) == 3 and not mesh.is_boundary(v) and mesh.is_manifold(v)
        # Clockwise: each next outgoing halfedge is cw_rotated of the previous one.
        out = list(mesh.halfedges(v))
        assert out[1] == mesh.cw_rotated_halfedge(out[0])
    assert set(mesh.faces(v0)) == {f0, f1, f3}
    assert set(mesh.faces(v1)) == {f0, f1, f2}
    assert set(mesh.faces(v2)) == {f0, f2, f3}
    assert set(mesh.faces(v3)) == {f1, f2, f3}
    assert mesh.find_halfedge(v0, v0) == Halfedge() and not mesh.find_halfedge(v0, v0).is_valid()
    assert not any(mesh.is_boundary(e) for e in mesh.edges())
    assert not any(mesh.is_boundary(f) for f in mesh.faces())
    assert mesh.is_triangle_mesh()
    assert mesh.check_topology() == []


def test_boundary_traversal():
    mesh = Mesh()
    v = [mesh.add_vertex((x, y, 0)) for x, y in [(0, 0), (1, 0), (0, 1)]]
    f = mesh.add_triangle(*v)
    h = mesh.halfedge(v[0])
    assert mesh.is_boundary(h) and mesh.face(h) == Face() and not mesh.face(h).is_valid()
    assert mesh.face(Edge(0), 0) == f and mesh.face(Edge(0), 1) == Face()
    assert mesh.is_boundary(f) and all(mesh.is_boundary(e) for e in mesh.edges())
    assert list(mesh.faces(v[0])) == [f]
    iso = mesh.add_vertex((5, 5, 5))
    assert mesh.is_isolated(iso) and mesh.is_boundary(iso)
    assert list(mesh.vertices(iso)) == [] and list(mesh.faces(iso)) == []
    assert mesh.halfedge(iso) == Halfedge() and mesh.valence(iso) == 0


def test_listing4_and_5_properties_exactly_as_printed():
    mesh, v, f = tetrahedron()
    prop = mesh.add_edge_vec3_property("my_prop")
    e = Edge(2)
    prop[e] = Vec3(1.0, 1.0, 1.0)
    assert prop[e] == Vec3(1.0, 1.0, 1.0)
    assert prop[Edge(0)] == Vec3(0.0, 0.0, 0.0)

    q = mesh.add_vertex_float_property("quality", 0.5)
    assert mesh.get_vertex_float_property("quality")[v[3]] == 0.5
    assert mesh.has_vertex_float_property("quality")
    assert mesh.vertex_float_property("quality", 9.0)[v[0]] == 0.5  # get-or-add: gets
    assert mesh.remove_vertex_float_property(q)
    assert not mesh.has_vertex_float_property("quality")
    assert mesh.vertex_float_property("quality", def_val=9.0)[v[0]] == 9.0  # get-or-add: adds


# ---------------------------------------------------------------- properties, every kind x type

@pytest.mark.parametrize("kind,type_", list(itertools.product(KINDS, TYPES)))
def test_property_forms_for_every_kind_and_type(kind, type_):
    H = KINDS[kind]
    default, value, dtype, comps = TYPES[type_]
    mesh, _, _ = tetrahedron()
    size = getattr(mesh, f"{kind if kind != 'vertex' else 'vertice'}s_size")()
    add = getattr(mesh, f"add_{kind}_{type_}_property")
    get = getattr(mesh, f"get_{kind}_{type_}_property")
    has = getattr(mesh, f"has_{kind}_{type_}_property")
    remove = getattr(mesh, f"remove_{kind}_{type_}_property")
    get_or_add = getattr(mesh, f"{kind}_{type_}_property")

    assert not has("p") and get("p") is None
    p = add("p", default)
    assert type(p).__name__ == f"{kind.capitalize()}{type_.capitalize()}Property"
    assert (p.name, p.kind, p.type) == ("p", kind, type_)
    assert len(p) == size
    assert p[H(0)] == pytest.approx(default) if comps == 1 else p[H(0)] == default
    assert p.default_value == p[H(size - 1)]
    assert has("p")
    assert getattr(mesh, f"has_{kind}_property")("p")
    assert getattr(mesh, f"{kind}_property_type")("p") == type_
    assert getattr(mesh, f"{kind}_properties")() == ["p"]
    assert meshpipe.property_names(mesh)[kind] == ["p"]

    # One array behind every handle on it.
    p[H(1)] = value
    assert get("p")[H(1)] == p[H(1)]
    assert get_or_add("p", default)[H(1)] == p[H(1)]
    assert type(getattr(mesh, f"get_{kind}_property")("p")) is type(p)
    if comps == 1:
        assert p[H(1)] == pytest.approx(value)
    else:
        assert p[H(1)] == value
        p[H(2)] = tuple(value)  # sequences convert implicitly
        assert p[H(2)] == value

    # Checked indexing: a bad handle raises IndexError, never crashes.
    for bad in (H(size), H(10 ** 6), H()):
        with pytest.raises(IndexError):
            p[bad]
        with pytest.raises(IndexError):
            p[bad] = value
    with pytest.raises(TypeError):
        p[Vertex(0) if H is not Vertex else Face(0)]

    # numpy view without copy.
    a = p.array()
    assert a.dtype == dtype
    assert a.shape == ((size,) if comps == 1 else (size, comps))
    assert np.shares_memory(a, p.array()) and np.shares_memory(a, np.asarray(p))
    a[0] = 42
    assert p[H(0)] == 42 if comps == 1 else list(p[H(0)]) == [42.0] * comps
    p[H(3)] = value
    assert np.allclose(a[3], np.asarray(value, dtype=dtype))

    # Name clashes and bad names.
    with pytest.raises(ValueError):
        add("p", default)
    other = "float" if type_ != "float" else "int"
    with pytest.raises(ValueError):
        getattr(mesh, f"{kind}_{other}_property")("p")
    with pytest.raises(ValueError):
        add("")
    with pytest.raises(ValueError):
        add("mp:secret")

    # Removal: the Python object raises KeyError afterwards; removing again is False.
    assert remove(p)
    assert not has("p") and get("p") is None and getattr(mesh, f"{kind}_properties")() == []
    assert not remove(p) and not remove("p")
    with pytest.raises(KeyError, match="removed from its mesh"):  # never a detached copy
        p[H(1)]
    with pytest.raises(KeyError):
        p[H(1)] = p.default_value
    fresh = get_or_add("p")
    assert len(fresh) == size
    assert not remove(p)  # a stale object does not remove the newer property of the same name
    assert remove("p")


def test_property_generic_helpers_and_internal_names():
    mesh, v, _ = tetrahedron()
    assert mesh.vertex_properties() == [] and mesh.face_properties() == []
    assert mesh.get_vertex_vec3_property("mp:point") is None
    assert not mesh.has_vertex_property("mp:point")
    assert not mesh.remove_vertex_property("mp:point")
    meshpipe.add_property(mesh, "face", "int", "label", 3)
    assert mesh.get_face_int_property("label").tolist() == [3, 3, 3, 3]
    assert meshpipe.get_property(mesh, "face", "label").type == "int"
    assert meshpipe.get_property(mesh, "face", "nothing") is None
    assert mesh.face_property_type("label") == "int" and mesh.face_property_type("x") is None
    assert mesh.remove_face_property("label") and not mesh.remove_face_property("label")
    with pytest.raises(ValueError):
        meshpipe.add_property(mesh, "corner", "int", "x")
    # Properties grow with the mesh.
    p = mesh.add_vertex_double_property("d", 1.5)
    mesh.add_vertex((2, 2, 2))
    assert len(p) == 5 and p[Vertex(4)] == 1.5
    assert repr(p) == "VertexDoubleProperty('d', size=5)"
    with pytest.raises(TypeError):
        iter(p)


def test_property_int_range_and_float32_rounding():
    mesh, v, _ = tetrahedron()
    p = mesh.add_vertex_int_property("i")
    p[v[0]] = 2 ** 31 - 1
    assert p[v[0]] == 2 ** 31 - 1
    with pytest.raises(TypeError):
        p[v[0]] = 2 ** 31
    f = mesh.add_vertex_float_property("f")
    f[v[0]] = 0.1
    assert f[v[0]] == pytest.approx(0.1, rel=1e-7) and f[v[0]] != 0.1  # stored as float32


# ---------------------------------------------------------------- Vec classes

def test_vec_classes():
    a = Vec3(1, 2, 3)
    assert (a.x, a.y, a.z) == (1.0, 2.0, 3.0)
    assert repr(a) == "Vec3(1, 2, 3)" and repr(Vec3(0.1, -2.5, 1e300)) == "Vec3(0.1, -2.5, 1e+300)"
    assert repr(Vec2(1, 2)) == "Vec2(1, 2)" and repr(Vec4(1, 2, 3, 4)) == "Vec4(1, 2, 3, 4)"
    assert len(a) == 3 and list(a) == [1.0, 2.0, 3.0] and a[-1] == 3.0 and tuple(a) == (1, 2, 3)
    with pytest.raises(IndexError):
        a[3]
    a[0] = 5
    a.y = 7
    assert a == Vec3(5, 7, 3) and a != Vec3(5, 7, 4)
    assert Vec3(1, 2, 3) + Vec3(1, 1, 1) == Vec3(2, 3, 4)
    assert Vec3(1, 2, 3) - (1, 1, 1) == Vec3(0, 1, 2)
    assert (1, 1, 1) + Vec3(1, 2, 3) == Vec3(2, 3, 4)
    assert 2 * Vec3(1, 2, 3) == Vec3(1, 2, 3) * 2 == Vec3(2, 4, 6)
    assert Vec3(2, 4, 6) / 2 == Vec3(1, 2, 3) and -Vec3(1, 0, 0) == Vec3(-1, 0, 0)
    assert Vec3(3, 4, 0).norm() == 5.0 and Vec3(3, 4, 0).squared_norm() == 25.0
    assert Vec3(3, 4, 0).normalized() == Vec3(0.6, 0.8, 0)
    assert Vec3(1, 2, 3).dot((4, 5, 6)) == 32.0
    assert Vec3(1, 0, 0).cross(Vec3(0, 1, 0)) == Vec3(0, 0, 1)
    assert not hasattr(Vec2(1, 2), "cross") and not hasattr(Vec2(1, 2), "z")
    assert Vec4(1, 2, 3, 4).w == 4.0
    assert Vec3() == Vec3(0, 0, 0) and Vec3(a) == a and Vec3(a) is not a
    assert Vec3([1, 2, 3]) == Vec3(np.array([1.0, 2.0, 3.0])) == Vec3.from_numpy(np.arange(1, 4))
    with pytest.raises(ValueError):
        Vec3([1, 2])
    with pytest.raises(ValueError):
        Vec3((1, 2, 3, 4))
    with pytest.raises(TypeError):
        Vec3("abc")
    n = np.asarray(Vec3(1, 2, 3))
    assert n.dtype == np.float64 and n.tolist() == [1, 2, 3]
    assert Vec3(1, 2, 3).to_numpy().tolist() == [1, 2, 3] == Vec3(1, 2, 3).tolist()
    assert np.asarray(Vec2(1, 2), dtype=np.float32).dtype == np.float32
    assert pickle.loads(pickle.dumps(Vec4(1, 2, 3, 4))) == Vec4(1, 2, 3, 4)
    b = copy.copy(a)
    b.x = -1
    assert a.x == 5
    assert distance(Vec3(0, 0, 0), (3, 4, 0)) == 5.0
    assert distance(Vec2(0, 0), Vec2(0, 2)) == 2.0


def test_vec_implicit_conversion_wherever_expected():
    mesh = Mesh()
    v0 = mesh.add_vertex((1, 2, 3))
    v1 = mesh.add_vertex([4, 5, 6])
    v2 = mesh.add_vertex(np.array([7.0, 8.0, 9.0]))
    assert [mesh.position(v) for v in (v0, v1, v2)] == [Vec3(1, 2, 3), Vec3(4, 5, 6), Vec3(7, 8, 9)]
    mesh.set_position(v0, (0, 0, 1))
    assert mesh.position(v0) == Vec3(0, 0, 1)
    with pytest.raises(TypeError):
        mesh.add_vertex((1, 2))
    with pytest.raises(TypeError):
        mesh.add_vertex("abc")


def test_bbox():
    mesh, _, _ = tetrahedron()
    box = mesh.bounds()
    assert isinstance(box, BBox)
    lo, hi = box
    assert lo == Vec3(0, 0, 0) and hi == Vec3(1, 1, 1)
    assert box.diagonal() == pytest.approx(3 ** 0.5) and box.center() == Vec3(0.5, 0.5, 0.5)
    assert Mesh().bounds().is_empty() and Mesh().bounds().diagonal() == 0.0
    b = BBox()
    b.add((1, 2, 3))
    assert b.min == b.max == Vec3(1, 2, 3) and not b.is_empty()


# ---------------------------------------------------------------- handles

def test_handles():
    v = Vertex(12)
    assert v.idx() == 12 and v.is_valid() and repr(v) == "Vertex(12)"
    assert repr(Halfedge(3)) == "Halfedge(3)" and repr(Edge(0)) == "Edge(0)"
    assert repr(Face(7)) == "Face(7)"
    assert Vertex().idx() == -1 and not Vertex().is_valid() and Vertex(-1) == Vertex()
    assert repr(Vertex()) == "Vertex(-1)"
    assert Vertex(3) == Vertex(3) and Vertex(3) != Vertex(4) and Vertex(3) < Vertex(4)
    assert Vertex(3) != Face(3)
    assert len({Vertex(1), Vertex(1), Vertex(2)}) == 2
    assert {Face(5): "x"}[Face(5)] == "x"
    assert hash(Edge(9)) == hash(Edge(9))
    assert sorted([Vertex(3), Vertex(1), Vertex(2)]) == [Vertex(1), Vertex(2), Vertex(3)]
    assert pickle.loads(pickle.dumps(Halfedge(5))) == Halfedge(5)
    assert meshpipe.handle_kind(Edge(1)) == "edge"
    with pytest.raises(ValueError):
        Vertex(2 ** 32)


def test_bad_handles_raise_index_error():
    mesh, v, f = tetrahedron()
    calls = [
        lambda: mesh.next_halfedge(Halfedge(12)),
        lambda: mesh.opposite_halfedge(Halfedge()),
        lambda: mesh.from_vertex(Halfedge(99)),
        lambda: mesh.to_vertex(Halfedge(99)),
        lambda: mesh.edge(Halfedge(99)),
        lambda: mesh.face(Halfedge(99)),
        lambda: mesh.halfedge(Vertex(4)),
        lambda: mesh.halfedge(Face(4)),
        lambda: mesh.halfedge(Edge(6), 0),
        lambda: mesh.halfedge(Edge(0), 2),
        lambda: mesh.vertex(Edge(0), 2),
        lambda: mesh.vertices(Vertex(4)),
        lambda: mesh.vertices(Face(99)),
        lambda: mesh.faces(Vertex(-1)),
        lambda: mesh.position(Vertex(4)),
        lambda: mesh.set_position(Vertex(4), (0, 0, 0)),
        lambda: mesh.valence(Vertex(4)),
        lambda: mesh.is_boundary(Edge(6)),
        lambda: mesh.is_deleted(Face(4)),
        lambda: mesh.delete_face(Face(4)),
        lambda: mesh.add_triangle(v[0], v[1], Vertex(4)),
        lambda: mesh.add_face([v[0], v[1], Vertex(9)]),
    ]
    for call in calls:
        with pytest.raises(IndexError):
            call()
    assert mesh.is_valid(Vertex(3)) and not mesh.is_valid(Vertex(4))
    assert mesh.check_topology() == []


# ---------------------------------------------------------------- iteration, numpy

def test_iterators_and_counts():
    mesh = grid(3)
    assert (mesh.n_vertices(), mesh.n_faces()) == (16, 18)
    assert list(mesh.vertices()) == [Vertex(i) for i in range(16)]
    assert len(list(mesh.halfedges())) == mesh.n_halfedges() == 2 * mesh.n_edges()
    assert len(list(mesh.edges())) == mesh.n_edges() == 33
    assert list(mesh.faces()) == [Face(i) for i in range(18)]
    it = mesh.vertices()
    del mesh
    gc.collect()
    assert len(list(it)) == 16  # the iterator keeps the mesh alive


def test_iterators_raise_once_the_mesh_renumbers():
    mesh = grid(3)
    it = mesh.vertices()
    next(it)
    for f in list(mesh.faces())[:10]:  # deleting while iterating is fine (marks only)
        mesh.delete_face(f)
    assert all(mesh.is_valid(v) and not mesh.is_deleted(v) for v in mesh.vertices())
    next(it)
    mesh.garbage_collection()
    with pytest.raises(ValueError, match="iterator was made"):
        next(it)
    ring = mesh.vertices(Vertex(mesh.n_vertices() - 1))
    loop = mesh.halfedges(Face(0))
    faces = mesh.faces()
    next(ring), next(loop), next(faces)
    mesh.clear()
    for stale in (ring, loop, faces):
        with pytest.raises(ValueError, match="iterator was made"):
            next(stale)


def test_points_view_shares_memory():
    mesh, v, _ = tetrahedron()
    pts = mesh.points()
    assert pts.shape == (4, 3) and pts.dtype == np.float64
    assert np.shares_memory(pts, mesh.points())
    assert pts.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    pts[3] = (5, 6, 7)
    assert mesh.position(v[3]) == Vec3(5, 6, 7)
    mesh.set_position(v[0], (-1, -2, -3))
    assert pts[0].tolist() == [-1, -2, -3]
    del mesh
    gc.collect()
    assert pts.sum() == 1 + 1 + 5 + 6 + 7 - 6  # the view keeps the mesh alive
    assert Mesh().points().shape == (0, 3)


def test_face_indices_and_from_arrays():
    mesh, v, f = tetrahedron()
    fi = mesh.face_indices()
    assert fi.shape == (4, 3) and fi.tolist() == [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]
    again = Mesh.from_arrays(mesh.points(), fi)
    assert again.face_indices().tolist() == fi.tolist()
    assert np.array_equal(again.points(), mesh.points())
    assert again.build_report["faces_added"] == 4 and again.build_report["boundary_edges"] == 0
    assert again.check_topology() == []
    poly = Mesh.from_arrays([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (2, 0, 0)],
                            [[0, 1, 2, 3], [1, 4, 2]])
    offsets, indices = poly.polygon_indices()
    assert offsets.tolist() == [0, 4, 7] and indices.tolist() == [0, 1, 2, 3, 1, 4, 2]
    with pytest.raises(ValueError):
        poly.face_indices()
    with pytest.raises(ValueError):
        Mesh.from_arrays([(0, 0, 0)], [[0, 1, 2]])
    with pytest.raises(ValueError):
        Mesh.from_arrays([(0, 0)], [[0, 0, 0]])
    # A non-manifold soup is repaired and reported.
    fan = Mesh.from_arrays([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, -1, 0)],
                           [[0, 1, 2], [0, 1, 3], [0, 1, 4], [2, 2, 3]])
    assert fan.build_report["nonmanifold_edges"] == 1
    assert fan.build_report["degenerate_faces"] == 1
    assert fan.check_topology() == []


def test_copy_is_deep():
    mesh, v, _ = tetrahedron()
    p = mesh.add_vertex_int_property("i", 1)
    other = mesh.copy()
    assert copy.deepcopy(mesh).n_faces() == 4 and copy.copy(mesh).n_vertices() == 4
    other.get_vertex_int_property("i")[v[0]] = 5
    other.set_position(v[0], (9, 9, 9))
    assert p[v[0]] == 1 and mesh.position(v[0]) == Vec3(0, 0, 0)


# ---------------------------------------------------------------- deletion

def test_deletion_and_garbage_collection_keep_topology_valid():
    mesh = grid(4)
    assert (mesh.n_vertices(), mesh.n_edges(), mesh.n_faces()) == (25, 56, 32)
    orig = mesh.add_vertex_int_property("orig")
    orig.array()[:] = np.arange(25)
    forig = mesh.add_face_int_property("orig")
    forig.array()[:] = np.arange(32)
    centre = Vertex(12)
    assert mesh.valence(centre) == 6 and not mesh.is_boundary(centre)

    mesh.delete_vertex(centre)
    assert mesh.is_deleted(centre) and mesh.has_garbage()
    assert mesh.check_topology() == []
    mesh.delete_face(Face(0))
    assert mesh.check_topology() == []
    mesh.delete_edge(mesh.find_edge(Vertex(23), Vertex(24)))
    assert mesh.check_topology() == []
    with pytest.raises(ValueError):
        list(mesh.vertices(centre))  # connectivity of a deleted element is not walked
    nv, ne, nf = mesh.n_vertices(), mesh.n_edges(), mesh.n_faces()
    assert nv < 25 and nf == 32 - 6 - 1 - 1
    assert len(list(mesh.vertices())) == nv and len(list(mesh.faces())) == nf
    assert len(list(mesh.edges())) == ne
    live_v = [orig[v] for v in mesh.vertices()]
    live_f = [forig[f] for f in mesh.faces()]
    assert mesh.vertices_size() == 25

    mesh.garbage_collection()
    assert not mesh.has_garbage()
    assert (mesh.n_vertices(), mesh.n_edges(), mesh.n_faces()) == (nv, ne, nf)
    assert mesh.vertices_size() == nv and mesh.faces_size() == nf
    assert mesh.check_topology() == [] and mesh.is_valid_topology()
    # Properties compacted in step, survivors in their old order.
    assert mesh.get_vertex_int_property("orig").tolist() == live_v
    assert mesh.get_face_int_property("orig").tolist() == live_f
    assert mesh.points().shape == (nv, 3)
    for v in mesh.vertices():
        assert mesh.position(v) == Vec3(live_v[v.idx()] % 5, live_v[v.idx()] // 5, 0)


@needs_bunny
def test_bunny_delete_many_faces_then_gc():
    mesh = meshpipe.load(BUNNY)
    for i in range(0, mesh.n_faces(), 7):
        mesh.delete_face(Face(i))
    assert mesh.check_topology() == []
    mesh.garbage_collection()
    assert mesh.n_faces() == 69451 - len(range(0, 69451, 7))
    assert mesh.check_topology() == []


# ---------------------------------------------------------------- exceptions

def test_exceptions_map_to_python_types():
    assert issubclass(TopologyError, ValueError) and issubclass(FormatError, ValueError)
    mesh, v, _ = tetrahedron()
    with pytest.raises(ValueError):
        mesh.add_triangle(v[0], v[0], v[1])  # repeated vertex
    with pytest.raises(TopologyError):
        mesh.add_triangle(v[0], v[0], v[1])
    with pytest.raises(TopologyError):
        mesh.add_triangle(v[0], v[2], v[1])  # closed tetrahedron: complex edge/vertex
    with pytest.raises(ValueError):
        mesh.add_face([v[0], v[1]])
    with pytest.raises(OSError):
        meshpipe.load(os.path.join(REPO_ROOT, "no", "such", "file.obj"))
    with pytest.raises(ValueError):
        meshpipe.load("mesh.unknown_extension")
    assert mesh.check_topology() == []


def test_format_error_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 5\n")
    with pytest.raises(FormatError) as info:
        meshpipe.load(bad)
    assert str(bad) in str(info.value) and info.value.file == str(bad)
    assert info.value.where == "line 3"
    lenient = meshpipe.load(str(bad), lenient=True)
    assert lenient.n_faces() == 0 and lenient.read_stats["skipped_faces"] == 1


# ---------------------------------------------------------------- file I/O

def test_save_and_load_roundtrip(tmp_path):
    mesh, v, f = tetrahedron()
    q = mesh.add_vertex_float_property("quality", 0.25)
    q[v[2]] = 0.75
    for name in ("t.ply", "t.obj", "t.stl"):
        path = tmp_path / name
        mesh.save(str(path))
        back = Mesh.load(path)
        assert (back.n_vertices(), back.n_faces()) == (4, 4), name
        assert back.check_topology() == []
        if name.endswith(".stl"):  # STL stores triangles apart: welded in first-use order
            assert sorted(map(tuple, back.points())) == sorted(map(tuple, mesh.points()))
        else:
            assert np.allclose(back.points(), mesh.points())
            assert back.face_indices().tolist() == mesh.face_indices().tolist()
    back = meshpipe.load(tmp_path / "t.ply")
    assert back.get_vertex_float_property("quality").tolist() == [0.25, 0.25, 0.75, 0.25]
    mesh.save(str(tmp_path / "a.ply"), ply_format="ascii")
    assert (tmp_path / "a.ply").read_bytes().startswith(b"ply\nformat ascii")
    meshpipe.save(mesh, str(tmp_path / "s.stl"), stl_binary=False)
    assert (tmp_path / "s.stl").read_text().startswith("solid")
    with pytest.raises(OSError):
        mesh.save(str(tmp_path / "missing_dir" / "x.ply"))
    with pytest.raises(ValueError):
        mesh.save(str(tmp_path / "x.ply"), ply_format="nonsense")


@needs_bunny
def test_bunny_loads():
    mesh = meshpipe.load(BUNNY)
    assert mesh.n_vertices() == 35947
    assert mesh.n_faces() == 69451
    assert mesh.n_edges() == 104288
    r = mesh.build_report
    assert r["input_vertices"] == 35947 and r["referenced_vertices"] == 34834
    assert r["boundary_edges"] == 223 and r["boundary_loops"] == 5 and r["components"] == 1
    assert sum(mesh.is_boundary(e) for e in mesh.edges()) == 223
    assert mesh.is_triangle_mesh() and mesh.check_topology() == []
    fi = mesh.face_indices()
    assert fi.shape == (69451, 3) and fi.max() < 35947
    assert mesh.points().shape == (35947, 3)
    same, report = meshpipe.load_with_report(BUNNY)
    assert report == r and same.n_faces() == 69451
    assert Mesh.load(BUNNY).n_vertices() == 35947


@needs_bunny
def test_load_progress_and_cancel():
    seen = []
    meshpipe.load(BUNNY, progress=seen.append)
    assert seen and all(0.0 <= x <= 1.0 for x in seen)
    with pytest.raises(KeyboardInterrupt):
        meshpipe.load(BUNNY, progress=lambda fraction: False)

    def boom(fraction):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        meshpipe.load(BUNNY, progress=boom)


@needs_bunny
def test_load_releases_the_gil_and_is_thread_safe():
    results = [None] * 3

    def work(i):
        results[i] = meshpipe.load(BUNNY).n_faces()

    threads = [threading.Thread(target=work, args=(i,)) for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == [69451] * 3
