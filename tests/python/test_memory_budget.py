"""memory= / --memory is the peak of the whole operation: a script opening a 1M-face store with
memory="64M" and running simplify, a selection, a conversion, delete + commit and compare, and
the CLI's import, info, simplify, export and compare with --memory 64M, each peak at no more
than 64 MiB beyond the process's own baseline (an interpreter that imported meshpipe and numpy;
the CLI reading a tiny file), plus 15% (the allocator's slack, which no budget accounts).
Each case runs in a child process of its own and reads its VmHWM (or the child's ru_maxrss).
Run with -s to see the table."""

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

BUDGET_MIB = 64
SLACK = 1.15
FACES = 1000000
CHUNK_FACES = 32768


def _exe():
    exe = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
    if not exe:
        pytest.skip("no meshpipe executable")
    return exe


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    """A 1M-face synthetic scan as a PLY and as a store of 32k-face chunks."""
    exe = _exe()
    d = tmp_path_factory.mktemp("budget")
    ply, store = d / "scan.ply", d / "scan.mps"
    for args in (["synth", str(ply), "--faces", str(FACES), "--seed", "5"],
                 ["import", str(ply), str(store), "--chunk-faces", str(CHUNK_FACES)]):
        r = subprocess.run([exe] + args, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    return d, ply, store


PRELUDE = textwrap.dedent("""
    import os, shutil, sys
    if os.environ.get("MESHPIPE_PYTHONPATH"):
        sys.path.insert(0, os.path.abspath(os.environ["MESHPIPE_PYTHONPATH"]))
    def hwm():
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM"):
                return int(line.split()[1]) / 1024
    import numpy
    import meshpipe as mp
    store, work, op = sys.argv[1], sys.argv[2], sys.argv[3]
    if op != "baseline":
        shutil.copytree(store, work)
        m = mp.open(work, memory="64M")
        assert m.n_faces() > 900000
    """)

OPS = {
    "baseline": "pass",
    "simplify": "r = mp.MeshSimplification.simplify(m, ratio=0.1); m.commit()\n"
                "assert abs(m.n_faces() - 0.1 * r['faces_before']) < 0.01 * r['faces_before']",
    "select_vertices_where": "s = m.select_vertices_where(lambda P: P[:, 0] > 0.0)\n"
                             "assert 0 < s.n_selected() < m.n_vertices()",
    "vertex_to_face_selection": "s = m.select_vertices_where(lambda P: P[:, 0] > 0.0)\n"
                                "f = m.vertex_to_face_selection(s)\n"
                                "assert 0 < f.n_selected() < m.n_faces()",
    "delete + commit": "n = m.n_faces()\n"
                       "s = m.select_vertices_where(lambda P: P[:, 0] > 0.0)\n"
                       "m.delete(s); m.commit()\n"
                       "assert 0 < m.n_faces() < n",
    "compare": "o = mp.open(store, memory='64M')\n"
               "r = mp.compare(m, o, samples=200000, memory='64M')\n"
               "assert r['symmetric']['max'] < 1e-9 * r['diagonal']",
    "the whole script": "mp.MeshSimplification.simplify(m, ratio=0.1); m.commit()\n"
                        "s = m.select_vertices_where(lambda P: P[:, 0] > 0.0)\n"
                        "f = m.vertex_to_face_selection(s)\n"
                        "m.delete(s); m.commit()\n"
                        "o = mp.open(store, memory='64M')\n"
                        "r = mp.compare(m, o, samples=200000, memory='64M')\n"
                        "assert r['symmetric']['max'] > 0",
}


def _python_peak(scan, op, n):
    d, _, store = scan
    code = PRELUDE + OPS[op] + "\nprint('PEAK', hwm())\n"
    env = dict(os.environ)
    env.pop("MESHPIPE_MEMORY_BUDGET", None)
    r = subprocess.run([sys.executable, "-c", code, str(store), str(d / f"work{n}.mps"), op],
                       capture_output=True, text=True, env=env, timeout=280)
    assert r.returncode == 0, r.stderr
    return float(r.stdout.split("PEAK")[-1])


def test_a_python_script_peaks_within_its_memory_budget(scan):
    baseline = _python_peak(scan, "baseline", 0)
    rows = []
    for n, op in enumerate(k for k in OPS if k != "baseline"):
        peak = _python_peak(scan, op, n + 1)
        rows.append((op, peak))
    print(f"\nPython, memory='{BUDGET_MIB}M', {FACES} faces in chunks of {CHUNK_FACES}: "
          f"baseline {baseline:.1f} MiB")
    for op, peak in rows:
        print(f"  {op:28s} peak {peak:6.1f} MiB = baseline + {peak - baseline:5.1f}")
    for op, peak in rows:
        assert peak - baseline <= BUDGET_MIB * SLACK, (op, peak, baseline)


def _cli_peak(args):
    """Runs the CLI in a child and returns its peak RSS in MiB (ru_maxrss of the only child)."""
    code = ("import resource, subprocess, sys\n"
            "r = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "assert r.returncode == 0, r.stderr\n"
            "print('PEAK', resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n")
    env = dict(os.environ)
    env.pop("MESHPIPE_MEMORY_BUDGET", None)
    r = subprocess.run([sys.executable, "-c", code] + args, capture_output=True, text=True,
                       env=env, timeout=280)
    assert r.returncode == 0, r.stderr
    return float(r.stdout.split("PEAK")[-1])


def test_the_cli_peaks_within_its_memory_budget(scan):
    exe = _exe()
    d, ply, store = scan
    tiny = d / "tiny.ply"
    subprocess.run([exe, "synth", str(tiny), "--faces", "100"], check=True, capture_output=True)
    baseline = _cli_peak([exe, "info", str(tiny)])
    m = ["--memory", f"{BUDGET_MIB}M"]
    cases = [
        ("import", [exe, "import", str(ply), str(d / "cli.mps"), "--chunk-faces",
                    str(CHUNK_FACES)] + m),
        ("info (store)", [exe, "info", str(store)] + m),
        ("simplify (store)", [exe, "simplify", str(store), str(d / "cli_s.mps"), "--ratio",
                              "0.1"] + m),
        ("simplify (file, out of core)", [exe, "simplify", str(ply), str(d / "cli_s.ply"),
                                          "--ratio", "0.1", "--tmp", str(d)] + m),
        ("export", [exe, "export", str(store), str(d / "cli_e.ply")] + m),
        ("compare (stores)", [exe, "compare", str(store), str(d / "cli.mps"), "--samples",
                              "200000"] + m),
    ]
    rows = [(name, _cli_peak(args)) for name, args in cases]
    print(f"\nCLI, --memory {BUDGET_MIB}M, {FACES} faces: baseline {baseline:.1f} MiB")
    for name, peak in rows:
        print(f"  {name:28s} peak {peak:6.1f} MiB = baseline + {peak - baseline:5.1f}")
    for name, peak in rows:
        assert peak - baseline <= BUDGET_MIB * SLACK, (name, peak, baseline)
