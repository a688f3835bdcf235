"""The demo's pipeline script (run by tools/demo.sh as `meshpipe run tools/demo_pipeline.py
STORE`): the same lines work on an in-memory mesh (`mp.open("scan.ply")`) and on a store."""

import sys
import time

import numpy as np

import meshpipe as mp

mesh = mp.open(sys.argv[1], memory=sys.argv[2] if len(sys.argv) > 2 else "")
print(mesh)
t = time.perf_counter()
rim = mesh.select_boundary_vertices()
print("boundary:", rim, "->", mesh.vertex_to_edge_selection(rim, 2))
# One vectorized pass for the bounding box (the predicate sees each chunk's positions).
lo, hi = [], []
mesh.select_vertices_where(lambda P: (lo.append(P.min(0)), hi.append(P.max(0)), P[:, 0] != P[:, 0])[-1])
lo, hi = np.min(lo, axis=0), np.max(hi, axis=0)
centre, radius = (lo + hi) / 2, 0.2 * np.linalg.norm(hi - lo)


def near_centre(P):
    return np.linalg.norm(P - centre, axis=1) < radius


ball = mesh.select_vertices_where(near_centre)
faces = mesh.vertex_to_face_selection(ball, 3)
print("ball:", ball, faces, "grown by 2 rings:", faces.copy().grow(2))
comps = mesh.connected_components()
print("components:", comps["n_components"], "largest:", max(comps["n_faces"]), "faces")
small = mesh.select_small_components(min_faces=50)
print("small components:", small)
r = mesh.delete(small)
print(f"after delete: {r['vertices']} vertices, {r['faces']} faces")
if isinstance(mesh, mp.ChunkedMesh):
    mesh.save_selection(mesh.vertex_to_face_selection(mesh.select_vertices_where(near_centre), 3),
                        "ball")
mesh.commit()
print(f"pipeline: {time.perf_counter() - t:.2f} s")
