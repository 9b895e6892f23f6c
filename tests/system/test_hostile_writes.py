"""Nothing lost, nothing hangs: vismap replaces only its own
bundles, and never leaves one only under a temporary name; child processes have a time limit
and die with their parent; write failures are one line, found before the work where they can
be; SIGTERM cleans up like Ctrl-C; stale temporary folders go, live ones stay; a shaded index
cannot lead out of its folder."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from baker.uvs import atlas as atlas_mod
from baker.uvs.plan import uv_problems
from baker.pipeline import bake as bake_module
from baker.common import folders, images
from baker.bundle import shaded as shaded_store
from viewer.cli import UNFINISHED
from baker.bundle.spec import foreign_entries, is_bundle
from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.common.errors import UserError
from baker.common.images import atomic_path, write_exr
from baker.meshes.mesh import Mesh
from baker.meshes.normals import crease_normals
from scenes.library import scene_path
from viewer.cli import main

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--resolution", "16", "--rays", "4", "--quiet"]


def bake(out: Path, *extra: str, scene: str = "open-plane") -> int:
    return main(["bake", str(scene_path(scene)), "-o", str(out), *SMALL, *extra])


def hashes(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): sha256_file(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


def siblings(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name != folder.name)


def run_python(code: str, *, env: dict | None = None, **kwargs) -> subprocess.Popen:
    """Start `python -c code` in the repository (vismap importable), with Ctrl-C's default
    handling even where the suite itself runs with SIGINT ignored (a background job of a shell
    without job control: Python then leaves SIGINT ignored, and the signal tests would hang)."""
    code = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler)\n" + textwrap.dedent(code)
    return subprocess.Popen([sys.executable, "-c", code], cwd=ROOT,
                            env=dict(os.environ, **(env or {})), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kwargs)


def wait_for(path: Path, proc: subprocess.Popen, seconds: float = 60.0) -> None:
    deadline = time.monotonic() + seconds
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.02)


def gone(pid: int, seconds: float = 10.0) -> bool:
    """True once process `pid` has exited (a zombie nobody reaps counts as exited)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.05)
    return False


# --- 1. only vismap's own bundles are replaced, and never lost in between ----------------------

@pytest.mark.parametrize("force", [False, True])
def test_folder_with_docs_and_a_stray_bake_json_is_refused(tmp_path, capsys, force):
    out = tmp_path / "site"
    (out / "docs").mkdir(parents=True)
    (out / "docs" / "index.md").write_text("precious")
    (out / "bake.json").write_text("{}")
    before = hashes(out)
    assert bake(out, *(["--force"] if force else [])) == 2
    one_line(capsys, "docs/", "not a vismap bundle")
    assert hashes(out) == before and siblings(out) == []


def test_a_bundle_with_shaded_maps_is_a_bundle_and_foreign_files_in_it_are_named(tmp_path, capsys):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    rgb = np.full((16, 16, 3), 0.5, np.float32)
    shaded_store.store_shaded(out, "ab" * 32, 10.0, "vm", rgb)
    assert is_bundle(out) and foreign_entries(out) == []
    assert bake(out, "--rays", "8") == 0                    # replaced: shaded/ went with it
    assert read_bundle(out).meta["rays"] == 8 and not (out / "shaded").exists()
    shaded_store.store_shaded(out, "ab" * 32, 10.0, "vm", rgb)
    (out / "shaded" / "notes.txt").write_text("mine")
    assert foreign_entries(out) == ["shaded/notes.txt"] and not is_bundle(out)
    assert bake(out, "--force") == 2
    one_line(capsys, "shaded/notes.txt")
    assert (out / "shaded" / "notes.txt").read_text() == "mine"


def test_an_incomplete_bundle_is_replaced_only_with_force(tmp_path, capsys):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    (out / "bake.json").unlink()
    assert bake(out) == 2
    one_line(capsys, "no bake.json", "--force")
    assert bake(out, "--force") == 0 and is_bundle(out)


def test_replace_without_the_atomic_exchange_leaves_nothing(tmp_path, monkeypatch):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    monkeypatch.setattr(folders, "_exchange", lambda a, b: False)
    assert bake(out, "--rays", "8") == 0
    assert read_bundle(out).meta["rays"] == 8 and siblings(out) == []


def test_replace_killed_between_the_two_renames_is_recovered(tmp_path, monkeypatch):
    """Where the exchange is missing, the old bundle sits as .NAME.old-* between two renames;
    a process killed right there leaves it, and the next call puts it back."""
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    before = hashes(out)
    proc = run_python(f"""
        import os, sys
        from baker.common import folders
        from viewer.cli import main
        folders._exchange = lambda a, b: False
        move_aside = folders._move_aside
        def die(target):
            move_aside(target)
            os._exit(9)          # killed: no clean-up at all
        folders._move_aside = die
        main(["bake", {str(scene_path("open-plane"))!r}, "-o", {str(out)!r}, "--resolution", "16",
              "--rays", "8", "--quiet"])
    """)
    proc.communicate(timeout=120)
    assert proc.returncode == 9
    assert not out.exists()
    left = siblings(out)
    assert any(n.startswith(".b.vm.old-") for n in left) and any(n.startswith(".b.vm.tmp-") for n in left)
    # the next call puts the old bundle back (and removes the dead writer's folder)
    monkeypatch.setattr(folders, "STALE_AFTER_S", 0.0)
    assert folders.recover(out) == out
    assert hashes(out) == before and read_bundle(out).meta["rays"] == 4
    assert bake(out, "--rays", "8") == 0
    assert read_bundle(out).meta["rays"] == 8 and siblings(out) == []


def test_recover_removes_an_old_folder_left_after_a_complete_replace(tmp_path):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    (tmp_path / ".b.vm.old-x1").mkdir()
    assert folders.recover(out) is None and siblings(out) == [] and is_bundle(out)


# --- 2. child processes are bounded and die with their parent ----------------------------------

def sphere(subdivisions=2, scale=1.0):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    v, f, n, _ = crease_normals(np.asarray(s.vertices) * scale, np.asarray(s.faces, np.int64), None)
    return Mesh(vertices=v, faces=f, normals=n, uvs=None, name="ball", source_sha256="", skipped_degenerate=0)


@pytest.mark.parametrize("scale", [1e18, 1e30, 1e-30])
def test_absurd_coordinates_still_get_an_atlas_in_time(monkeypatch, scale):
    # xatlas never returned on an icosphere scaled by 1e18 or more: it now works on a unit copy
    monkeypatch.setenv(atlas_mod.TIMEOUT_ENV, "30")
    mesh, source = atlas_mod.ensure_uvs(sphere(scale=scale), "atlas", resolution=64)
    assert source == "xatlas" and uv_problems(mesh) is None


def test_a_hanging_worker_is_stopped_by_the_time_limit(tmp_path, monkeypatch):
    pid_file = tmp_path / "pid"
    hang = tmp_path / "hang.py"
    hang.write_text(f"import os, time\nopen({str(pid_file)!r}, 'w').write(str(os.getpid()))\n"
                    "time.sleep(600)\n")
    monkeypatch.setattr(atlas_mod, "WORKER_COMMAND", (sys.executable, str(hang)))
    monkeypatch.setenv(atlas_mod.TIMEOUT_ENV, "1.5")
    t0 = time.monotonic()
    with pytest.raises(UserError, match=r"did not finish within 1.5 s .*VISMAP_CHILD_TIMEOUT"):
        atlas_mod.ensure_uvs(sphere(), "atlas", resolution=64)
    assert time.monotonic() - t0 < 20
    assert gone(int(pid_file.read_text()), 1.0)


def test_a_bad_timeout_value_is_one_line(monkeypatch):
    monkeypatch.setenv(atlas_mod.TIMEOUT_ENV, "soon")
    with pytest.raises(UserError, match="VISMAP_CHILD_TIMEOUT"):
        atlas_mod.child_timeout(100)
    monkeypatch.delenv(atlas_mod.TIMEOUT_ENV)
    assert atlas_mod.child_timeout(10) == 60.0 and atlas_mod.child_timeout(10**7) > 60.0


@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM"])
def test_the_worker_dies_with_its_parent(tmp_path, monkeypatch, how):
    """The parent killed outright (no clean-up): PR_SET_PDEATHSIG takes the worker with it, and
    the next atlas removes the dead parent's temporary folder; the parent terminated: its
    `finally` kills the worker and removes the folder, and it exits 143."""
    pid_file = tmp_path / "worker.pid"
    worker = tmp_path / "worker.py"
    worker.write_text("import os, sys, time\nfrom baker.uvs.xatlas_worker import die_with_parent\n"
                      f"die_with_parent()\nopen({str(pid_file)!r}, 'w').write(str(os.getpid()))\n"
                      "time.sleep(600)\n")
    work = tmp_path / "tmp"
    work.mkdir()
    proc = run_python(f"""
        import sys
        from baker.uvs import atlas
        from viewer.cli import main
        atlas.WORKER_COMMAND = (sys.executable, {str(worker)!r})
        sys.exit(main(["bake", {str(scene_path("open-plane"))!r}, "-o", {str(tmp_path / "o.vm")!r},
                       "--uv", "atlas", "--resolution", "16", "--rays", "4", "--quiet"]))
    """, env={"TMPDIR": str(work), "PYTHONPATH": str(ROOT)})
    wait_for(pid_file, proc)
    worker_pid = int(pid_file.read_text())
    proc.send_signal(getattr(signal, how))
    _, err = proc.communicate(timeout=30)
    assert gone(worker_pid), "the xatlas worker outlived its parent"
    if how == "SIGTERM":
        assert proc.returncode == 143 and "terminated" in err and "Traceback" not in err, err
        assert list(work.iterdir()) == []          # the worker's temporary folder went too
    else:
        assert [p.name[:14] for p in work.iterdir()] == ["vismap-xatlas-"]
        monkeypatch.setattr(folders, "STALE_AFTER_S", 0.0)
        monkeypatch.setattr(tempfile, "tempdir", str(work))
        atlas_mod.ensure_uvs(sphere(), "atlas", resolution=64)
        assert list(work.iterdir()) == []
    assert not (tmp_path / "o.vm").exists()


# --- 4. write failures: found before the work, or one line after it ---------------------------

@pytest.mark.parametrize("where", ["/proc/x.vm", "/sys/x.vm", "/proc/self/nope/x.vm"])
def test_output_where_nothing_can_be_written_is_refused_before_baking(monkeypatch, capsys, where):
    def no_bake(*args, **kwargs):
        raise AssertionError("the bake started")

    monkeypatch.setattr(bake_module, "bake_mesh", no_bake)
    assert main(["bake", str(scene_path("open-plane")), "-o", where, *SMALL]) == 2
    one_line(capsys, where, "cannot write")


def test_a_full_disk_in_the_gltf_write_is_one_line_and_the_old_bundle_stays(tmp_path, monkeypatch, capsys):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    before = hashes(out)
    write_bytes = Path.write_bytes

    def full(self, data):
        if self.name == "mesh.glb":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return write_bytes(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    assert bake(out, "--rays", "8") == 2
    one_line(capsys, str(out), "No space left on device")
    assert hashes(out) == before and siblings(out) == []


def test_a_failed_rename_is_one_line(tmp_path, monkeypatch, capsys):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    before = hashes(out)

    def refuse(a, b):
        raise OSError(errno.EACCES, os.strerror(errno.EACCES), str(b))

    monkeypatch.setattr(folders, "_exchange", refuse)
    assert bake(out, "--rays", "8") == 2
    one_line(capsys, "Permission denied")
    assert hashes(out) == before and siblings(out) == []


def test_atomic_path_turns_an_os_error_into_one_line(tmp_path):
    target = tmp_path / "x.json"
    with pytest.raises(UserError, match=r"x.json: cannot write \(No space left on device\)"):
        with atomic_path(target):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    assert list(tmp_path.iterdir()) == []


def test_shade_into_a_read_only_bundle_is_one_line(tmp_path, monkeypatch, capsys):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    env = tmp_path / "sky.exr"
    write_exr(env, np.ones((16, 32, 3), np.float32))
    before = hashes(out)

    def read_only(folder):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(folder))

    monkeypatch.setattr(shaded_store, "_index_lock", read_only)
    assert main(["shade", str(out), str(env), "--quiet"]) == 2
    one_line(capsys, "shaded", "Read-only file system", "--no-store")
    assert hashes(out) == before


# --- 5. SIGTERM and stale temporary folders ------------------------------------------------------

def test_sigterm_during_the_trace_leaves_the_old_bundle_and_no_debris(tmp_path):
    out = tmp_path / "mask.vm"
    assert bake(out, scene="face-mask") == 0
    before = hashes(out)
    flag = tmp_path.with_name(tmp_path.name + "-tracing")   # not beside the bundle
    proc = run_python(f"""
        import sys
        from baker.rays import tiles
        from viewer.cli import main
        trace = tiles.visibility_at_points
        def traced(*args, **kwargs):
            open({str(flag)!r}, "w").close()
            return trace(*args, **kwargs)
        tiles.visibility_at_points = traced
        sys.exit(main(["bake", {str(scene_path("face-mask"))!r}, "-o", {str(out)!r},
                       "--resolution", "64", "--rays", "4096", "--quiet"]))
    """)
    wait_for(flag, proc)
    time.sleep(0.3)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip() == f"vismap bake: terminated; {UNFINISHED}"
    assert hashes(out) == before and siblings(out) == []
    assert bake(out, scene="face-mask") == 0


def test_stale_temporary_folders_go_and_live_ones_stay(tmp_path):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    dead, live, young = (tmp_path / f".b.vm.tmp-{n}" for n in ("dead", "live", "young"))
    for folder in (dead, live, young):
        folder.mkdir()
        (folder / "visibility.exr").write_bytes(b"x" * 1000)
    old = time.time() - 3600
    for folder in (dead, live):
        os.utime(folder, (old, old))
    fd = os.open(live, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)          # a writer still at work
        assert bake(out, "--rays", "8") == 0
        assert not dead.exists() and live.exists() and young.exists()
        assert siblings(out) == [live.name, young.name]
    finally:
        os.close(fd)
    # the writer gone: the next bake removes it (the young one once it is old enough)
    assert folders.remove_stale(out) == [live]


# --- 9. a shaded index cannot lead out of its folder -------------------------------------------

@pytest.mark.parametrize("name", ["../../etc/x.exr", "ABSOLUTE", "../vm-0123456789abcdef-rot000.000.exr",
                                  "vm-0123456789abcdef-rot000.000.exr/../../../x.exr", 7])
def test_index_entries_that_leave_the_folder_are_ignored(tmp_path, name):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    sha = "ab" * 32
    rgb = np.full((16, 16, 3), 0.5, np.float32)
    stored = shaded_store.store_shaded(out, sha, 0.0, "vm", rgb)
    # an image outside the bundle that a crafted entry points at
    outside = tmp_path / "etc" / "x.exr"
    outside.parent.mkdir()
    write_exr(outside, np.full((16, 16, 3), 9.0, np.float32))
    if name == "ABSOLUTE":
        name = str(outside)
    index_path = out / "shaded" / "index.json"
    index = json.loads(index_path.read_text())
    (entry,) = index["entries"]
    index["entries"] = [dict(entry, file=name, model="reference")]
    index_path.write_text(json.dumps(index))
    assert shaded_store.list_shaded(out) == []
    assert shaded_store.find_shaded(out, sha, 0.0, "reference") is None
    assert "no shaded maps" in shaded_store.describe_shaded(out)
    # the store's own entry still works
    index["entries"].append(entry)
    index_path.write_text(json.dumps(index))
    assert [e["file"] for e in shaded_store.list_shaded(out)] == [stored.name]
    np.testing.assert_array_equal(shaded_store.find_shaded(out, sha, 0.0, "vm"), rgb)


def test_malformed_index_entries_are_ignored(tmp_path):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    (out / "shaded").mkdir()
    good = {"file": "vm-" + "ab" * 8 + "-rot000.000.exr", "model": "vm", "env_sha256": "ab" * 32,
            "rotation_deg": 0.0}
    for entries in ([1, "x", None], {"a": 1}, [dict(good, rotation_deg="0")],
                    [dict(good, albedo=float("nan"))], [dict(good, model="evil")]):
        (out / "shaded" / "index.json").write_text(json.dumps({"version": 1, "entries": entries}))
        assert shaded_store._read_index(out / "shaded") == []


def test_file_and_store_probes_find_unwritable_places_before_the_work(tmp_path, monkeypatch):
    from baker.common.images import check_writable

    check_writable(tmp_path / "new" / "deeper" / "x.exr")         # creatable: fine, nothing left
    assert list(tmp_path.iterdir()) == []
    for where in ("/proc/x.exr", "/sys/x.exr"):
        with pytest.raises(UserError, match="cannot write in"):
            check_writable(where)
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    shaded_store.check_store(out)
    assert foreign_entries(out) == []

    def read_only(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(images.tempfile, "mkstemp", read_only)
    with pytest.raises(UserError, match=r"shaded/index.json: cannot write .*Read-only file system.*--no-store"):
        shaded_store.check_store(out)


@pytest.mark.parametrize("stage", ["baker.pipeline.bake:load_mesh", "baker.uvs.atlas:_run_xatlas",
                                   "baker.bundle.write:_write_glb"])
@pytest.mark.parametrize("how,code,word", [("SIGINT", 130, "interrupted"), ("SIGTERM", 143, "terminated")])
def test_a_signal_at_each_stage_leaves_the_old_bundle_and_no_debris(tmp_path, stage, how, code, word):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    before = hashes(out)
    flag = tmp_path.with_name(tmp_path.name + "-stage")
    module, name = stage.split(":")
    proc = run_python(f"""
        import sys, time, importlib
        from viewer.cli import main
        module = importlib.import_module({module!r})
        original = getattr(module, {name!r})
        def stage(*args, **kwargs):
            open({str(flag)!r}, "w").close()
            time.sleep(30)           # the signal arrives in here
            return original(*args, **kwargs)
        setattr(module, {name!r}, stage)
        sys.exit(main(["bake", {str(scene_path("open-plane"))!r}, "-o", {str(out)!r}, "--uv", "atlas",
                       "--resolution", "16", "--rays", "8", "--quiet"]))
    """)
    wait_for(flag, proc)
    proc.send_signal(getattr(signal, how))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code and err.strip() == f"vismap bake: {word}; {UNFINISHED}", err
    assert hashes(out) == before and siblings(out) == []


def test_storing_a_map_removes_the_temporary_files_of_a_killed_store(tmp_path):
    out = tmp_path / "b.vm"
    assert bake(out) == 0
    rgb = np.full((16, 16, 3), 0.5, np.float32)
    shaded_store.store_shaded(out, "ab" * 32, 0.0, "vm", rgb)
    dead = [out / "shaded" / ".index.k1ll3d_x.json", out / "shaded" / ".vm-abababababababab-rot000.000.k1ll3d_x.exr"]
    for path in dead:
        path.write_bytes(b"partial")
    assert is_bundle(out)                       # vismap's own leftovers are no foreign files
    shaded_store.store_shaded(out, "ab" * 32, 5.0, "vm", rgb)
    assert not any(p.exists() for p in dead) and len(shaded_store.list_shaded(out)) == 2
