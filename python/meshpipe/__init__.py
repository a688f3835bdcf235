"""MeshPipe: huge 3D-scanned meshes from Python.

The classes and functions come from the compiled extension ``meshpipe._meshpipe``:

* ``Vec2``, ``Vec3``, ``Vec4`` -- double vectors; a tuple, list or numpy array of the right
  length is accepted wherever one is expected. ``distance(a, b)``. ``BBox``.
* ``Vertex``, ``Halfedge``, ``Edge``, ``Face`` -- element handles (``Vertex(12).idx() == 12``).
* ``Mesh`` -- the halfedge mesh: ``add_vertex``/``add_triangle``/``add_quad``/``add_face``,
  traversal (``next_halfedge``, ``opposite_halfedge``, ``from_vertex``, ``to_vertex``,
  ``edge``, ``halfedge``, ...), iterators (``mesh.vertices()``, ``mesh.vertices(f)``,
  ``mesh.faces(v)``, ...), numpy views (``points()``, ``Property.array()``), deletion,
  ``garbage_collection()``, ``check_topology()``, and typed properties for every element kind
  (vertex/halfedge/edge/face) and type (int/float/double/vec2/vec3/vec4)::

      prop = mesh.add_edge_vec3_property("my_prop")
      prop[e] = Vec3(1.0, 1.0, 1.0)

* ``load(path)``, ``load_with_report(path)``, ``Mesh.load(path)``, ``mesh.save(path)``.
* ``open(path)`` -- a store (``.mps``, made by ``meshpipe import`` or ``import_mesh``) as a
  ``ChunkedMesh`` paged under a memory budget, or a file loaded as an in-memory ``Mesh``: the
  same selection API answers on both, with the same results::

      mesh = mp.open("scan.mps")          # or mp.open("bunny.obj")
      s = mesh.select_vertices_where(lambda P: np.linalg.norm(P, axis=1) < 0.15)
      e = mesh.vertex_to_edge_selection(s)            # EdgeSelection (n)
      mesh.delete(mesh.select_small_components(min_faces=500))
      mesh.commit()

* Selections: ``VertexSelection``, ``HalfedgeSelection``, ``EdgeSelection``,
  ``FaceSelection`` (base ``Selection``): ``select_all_*``, ``empty_*_selection``,
  ``select_boundary_*``, ``select_*_by_expr``, ``select_*_where``, ``select_*_inside(Box(..) |
  Sphere(..))``, the ``x_to_y_selection`` conversions, ``grow``/``shrink``/``flood``,
  ``invert``/``combine``/``intersect``/``subtract``, numpy masks; ``connected_components``,
  ``select_small_components``, ``delete``.

Errors: ``TopologyError`` and ``FormatError`` are ValueErrors, invalid arguments raise
ValueError, bad handles IndexError, I/O failures OSError, memory budget MemoryError, and a
cancelled operation KeyboardInterrupt.
"""

from . import _meshpipe
from ._meshpipe import *  # noqa: F401,F403 (the public API)
from ._meshpipe import (  # noqa: F401 (explicit for readers and linters)
    BBox,
    Box,
    ChunkedMesh,
    Edge,
    EdgeSelection,
    Face,
    FaceSelection,
    FormatError,
    Halfedge,
    HalfedgeSelection,
    Mesh,
    Selection,
    Sphere,
    TopologyError,
    Vec2,
    Vec3,
    Vec4,
    Vertex,
    VertexSelection,
    __version__,
    distance,
    import_mesh,
    load,
    load_with_report,
    save,
)

#: Element kinds, as spelled in the property method names.
ELEMENT_KINDS = ("vertex", "halfedge", "edge", "face")
#: Property value types, as spelled in the property method names.
PROPERTY_TYPES = ("int", "float", "double", "vec2", "vec3", "vec4")

_HANDLE_KIND = {Vertex: "vertex", Halfedge: "halfedge", Edge: "edge", Face: "face"}


def _check_mesh(mesh, what):
    if not isinstance(mesh, (Mesh, ChunkedMesh)):
        raise TypeError(f"{what}: a Mesh or ChunkedMesh is expected, not {type(mesh).__name__}")


def _check_kind_type(kind, type=None):
    if kind not in ELEMENT_KINDS:
        raise ValueError(f"unknown element kind {kind!r}; expected one of {ELEMENT_KINDS}")
    if type is not None and type not in PROPERTY_TYPES:
        raise ValueError(f"unknown property type {type!r}; expected one of {PROPERTY_TYPES}")


def add_property(mesh, kind, type, name, default_value=None):
    """``mesh.add_<kind>_<type>_property(name, default_value)`` with kind and type as strings.

    Example: ``add_property(mesh, "vertex", "float", "quality", 1.0)``.
    """
    _check_mesh(mesh, "add_property")
    _check_kind_type(kind, type)
    method = getattr(mesh, f"add_{kind}_{type}_property")
    return method(name) if default_value is None else method(name, default_value)


def get_property(mesh, kind, name):
    """The ``kind`` property called ``name`` whatever its type (e.g. a VertexVec3Property), or
    None."""
    _check_mesh(mesh, "get_property")
    _check_kind_type(kind)
    return getattr(mesh, f"get_{kind}_property")(name)


def property_names(mesh):
    """``{kind: [names]}`` for every element kind."""
    _check_mesh(mesh, "property_names")
    return {kind: getattr(mesh, f"{kind}_properties")() for kind in ELEMENT_KINDS}


def handle_kind(handle):
    """``"vertex"``, ``"halfedge"``, ``"edge"`` or ``"face"`` for a handle."""
    try:
        return _HANDLE_KIND[type(handle)]
    except KeyError:
        raise TypeError(f"not a mesh element handle: {handle!r}") from None


def triangle_mesh(points, triangles):
    """A Mesh from an (n, 3) point array and an (m, 3) triangle index array (see
    ``Mesh.from_arrays``, which also takes polygons)."""
    return Mesh.from_arrays(points, triangles)


def is_store(path):
    """True if ``path`` is a MeshPipe store (a directory with a manifest.json)."""
    import os

    return os.path.isdir(path) and os.path.isfile(os.path.join(path, "manifest.json"))


def open(path, memory="", lenient=False):  # noqa: A001 (the public name of the API)
    """Open ``path`` for scripting: a store as a ``ChunkedMesh`` (paged through a cache of
    ``memory`` bytes, e.g. ``"1G"``), any other path as a file loaded into an in-memory
    ``Mesh``. The same pipeline script then runs on the small test scan and on the
    billion-triangle store."""
    import os

    path = os.fspath(path)
    if is_store(path):
        return ChunkedMesh.open(path, memory)
    if os.path.isdir(path):
        raise ValueError(f"{path}: a directory without manifest.json is not a MeshPipe store")
    if not os.path.exists(path):
        what = "store" if path.rstrip("/").endswith(".mps") else "file"
        raise FileNotFoundError(f"{path}: no such {what}")
    return load(path, lenient=lenient)
