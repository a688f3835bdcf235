"""A process killed at any moment (kill -9) leaves either a complete output or none: a store
being imported or simplified, a file being converted or exported never appears half-made
under its name, leftovers never block the next run, and the input is untouched."""

import os
import shutil
import signal
import subprocess
import time

import pytest

import meshpipe as mp

EXE = os.environ.get("MESHPIPE_EXE") or shutil.which("meshpipe")
needs_cli = pytest.mark.skipif(EXE is None, reason="no meshpipe executable")


def run(*args):
    r = subprocess.run([EXE, *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def kill_after(args, delay):
    """Start `meshpipe args`, kill -9 it after `delay` seconds; True if it finished first."""
    p = subprocess.Popen([EXE, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         env=dict(os.environ, MESHPIPE_PROGRESS="0"))
    time.sleep(delay)
    finished = p.poll() is not None
    if not finished:
        p.send_signal(signal.SIGKILL)
    p.wait()
    return finished and p.returncode == 0


@pytest.fixture(scope="module")
def scan(tmp_path_factory):
    d = tmp_path_factory.mktemp("crash")
    ply = str(d / "scan.ply")
    run("synth", ply, "--faces", "600000")
    store = str(d / "scan.mps")
    run("import", ply, store, "--chunk-faces", "32768")
    return ply, store


def leftovers(directory, stem):
    return sorted(n for n in os.listdir(directory) if n.startswith(stem + ".") and
                  ("partial-" in n or "import-tmp-" in n))


@needs_cli
@pytest.mark.parametrize("delay", [0.05, 0.3, 0.8])
def test_killed_import_leaves_no_store(scan, tmp_path, delay):
    ply, _ = scan
    out = str(tmp_path / "new.mps")
    if kill_after(["import", ply, out, "--chunk-faces", "32768"], delay):
        assert mp.open(out).n_faces() > 0  # finished before the kill: complete
        return
    assert not os.path.exists(out), os.listdir(tmp_path)
    # the next import into the same name works and clears what the killed one left
    run("import", ply, out, "--chunk-faces", "32768")
    assert leftovers(tmp_path, "new") == []
    assert "ok" in run("verify", out)


@needs_cli
@pytest.mark.parametrize("delay", [0.1, 0.5, 1.0])
def test_killed_store_simplification_leaves_no_output(scan, tmp_path, delay):
    _, store = scan
    before = mp.open(store).n_faces()
    out = str(tmp_path / "small.mps")
    args = ["simplify", store, out, "--ratio", "0.1", "--memory", "64M"]
    if kill_after(args, delay):
        assert mp.open(out).n_faces() < before / 5
        return
    assert not os.path.exists(out), os.listdir(tmp_path)
    assert mp.open(store).n_faces() == before and "ok" in run("verify", store)
    run(*args)
    assert mp.open(out).n_faces() < before / 5
    assert leftovers(tmp_path, "small") == []


@needs_cli
@pytest.mark.parametrize("command", ["convert", "export"])
def test_killed_file_writes_leave_the_old_file_or_none(scan, tmp_path, command):
    ply, store = scan
    out = str(tmp_path / "out.obj")
    src = ply if command == "convert" else store
    for delay in (0.05, 0.2, 0.5):
        if os.path.exists(out):
            os.remove(out)
        if kill_after([command, src, out], delay):
            break
        assert not os.path.exists(out)  # never a truncated file under the name
    # an existing file stays as it was when a write into it fails
    with open(out, "w") as f:
        f.write("# an older file\n")
    r = subprocess.run([EXE, command, str(tmp_path / "missing.ply") if command == "convert"
                        else str(tmp_path / "missing.mps"), out], capture_output=True, text=True)
    assert r.returncode != 0
    assert open(out).read() == "# an older file\n"
