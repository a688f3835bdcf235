#!/usr/bin/env python3
"""Selection throughput on a store: the per-element lambda (select_vertices_by_expr) against the
vectorized predicate (select_vertices_where), Boolean operators, counts, conversion and grow.

  /usr/bin/python3 bench/bench_select.py [--faces 50M] [--memory 1G] [--work DIR] [--build DIR]

Makes a synthetic scan of --faces faces with `meshpipe synth`, imports it (both kept in --work
for the next run), then prints one row per operation: seconds and million elements per second.
"""

import argparse
import os
import subprocess
import sys
import time


def parse_count(s):
    mult = {"k": 10**3, "K": 10**3, "M": 10**6, "G": 10**9}
    return int(float(s[:-1]) * mult[s[-1]]) if s[-1] in mult else int(s)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--faces", default="50M")
    ap.add_argument("--memory", default="1G")
    ap.add_argument("--work", default="/tmp/meshpipe-bench")
    ap.add_argument("--build", default="build")
    a = ap.parse_args()
    sys.path.insert(0, os.path.join(a.build, "python"))
    import numpy as np

    import meshpipe as mp

    exe = os.path.join(a.build, "tools", "meshpipe")
    os.makedirs(a.work, exist_ok=True)
    ply = os.path.join(a.work, f"synth_{a.faces}.ply")
    store = os.path.join(a.work, f"synth_{a.faces}.mps")
    if not os.path.exists(ply):
        subprocess.run([exe, "synth", ply, "--faces", a.faces, "--seed", "11"], check=True,
                       stdout=subprocess.DEVNULL)
    if not os.path.exists(store):
        subprocess.run([exe, "import", ply, store, "--memory", a.memory], check=True,
                       stdout=subprocess.DEVNULL)
    os.environ["MESHPIPE_PROGRESS"] = "0"
    mesh = mp.open(store, memory=a.memory)
    nv, nf = mesh.n_vertices(), mesh.n_faces()
    print(f"store {store}: {nv} vertices, {nf} faces, {mesh.n_chunks()} chunks, budget {a.memory}")
    t = time.perf_counter()
    mesh.select_all_vertices()  # builds the seam index once (one pass over the chunks)
    print(f"{'seam index (first selection)':36s} {time.perf_counter() - t:8.2f} s")

    rows = []

    def run(name, n, fn, reps=1):
        best = None
        for _ in range(reps):
            t = time.perf_counter()
            out = fn()
            dt = time.perf_counter() - t
            best = dt if best is None else min(best, dt)
        rows.append((name, best, n / best / 1e6))
        print(f"{name:36s} {best:8.3f} s {n / best / 1e6:10.1f} M elements/s", flush=True)
        return out

    c = mp.Vec3(0.0, 0.0, 0.0)
    # Dense selections (mixed inside every chunk), so that Boolean operators work on bits and
    # not on the all-set / all-clear shortcut of uniform chunks.
    where = run("select_vertices_where (numpy)", nv,
                lambda: mesh.select_vertices_where(
                    lambda P: (np.floor(P[:, 0] * 7.3) + np.floor(P[:, 1] * 5.1)) % 2 == 0), 2)
    a2 = run("select_vertices_where (2nd pattern)", nv,
             lambda: mesh.select_vertices_where(lambda P: (P[:, 2] * 1e4).astype(np.int64) % 3 == 0),
             2)
    print(f"  selected: {where.n_selected()} and {a2.n_selected()} of {nv}; bitset "
          f"{where.memory_bytes() >> 10} KiB")
    run("n_selected", nv, lambda: where.n_selected(), 3)
    run("combine (or)", nv, lambda: where.copy().combine(a2), 3)
    run("intersect (and)", nv, lambda: where.copy().intersect(a2), 3)
    run("invert", nv, lambda: where.copy().invert(), 3)
    run("vertex_to_face_selection", nf, lambda: mesh.vertex_to_face_selection(where, 3))
    run("grow(1) vertices", nv, lambda: where.copy().grow(1))
    run("select_vertices_by_expr (lambda: True)", nv,
        lambda: mesh.select_vertices_by_expr(lambda v: True))
    run("select_vertices_by_expr (paper lambda)", nv,
        lambda: mesh.select_vertices_by_expr(lambda v: mp.distance(mesh.position(v), c) < 1.0))


if __name__ == "__main__":
    main()
