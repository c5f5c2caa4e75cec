"""The package's numba cache follows its sources: an edit of a file that imports numba, or of
a package file such a file imports (a callee, a constant frozen into a kernel), drops the
cached kernels; numba itself only notices edits of the kernel's own file."""

from __future__ import annotations

from pathlib import Path

from smpc_gym.kernel_cache import STAMP, kernel_sources, refresh_kernel_cache


def _tree(root: Path) -> Path:
    (root / "sub" / "__pycache__").mkdir(parents=True)
    (root / "kernels.py").write_text("from numba import njit\n\nfrom .consts import X\n"
                                     "from .sub import callee\n")
    (root / "consts.py").write_text("X = 1\n")
    (root / "sub" / "__init__.py").write_text("")
    (root / "sub" / "callee.py").write_text("def g():\n    return 2\n")
    (root / "cli.py").write_text("from .kernels import X\n")  # imports kernels, not imported
    cached = root / "sub" / "__pycache__" / "callee.g-1.py311.nbi"
    cached.write_bytes(b"index")
    return cached


def test_the_kernel_sources_are_the_numba_files_and_what_they_import(tmp_path):
    _tree(tmp_path)
    assert [p.relative_to(tmp_path).as_posix() for p in kernel_sources(tmp_path)] == [
        "consts.py", "kernels.py", "sub/__init__.py", "sub/callee.py"]


def test_an_edit_a_kernel_depends_on_drops_the_cached_kernels_and_nothing_else(tmp_path):
    cached = _tree(tmp_path)
    pyc = cached.parent / "kept.cpython-311.pyc"
    pyc.write_bytes(b"bytecode")
    assert refresh_kernel_cache(tmp_path)  # no stamp yet: caches of unknown sources go
    assert not cached.exists() and pyc.exists()
    assert (tmp_path / "__pycache__" / STAMP).is_file()

    cached.write_bytes(b"index")
    (cached.parent / "callee.g-1.py311.1.nbc").write_bytes(b"code")
    assert not refresh_kernel_cache(tmp_path)  # same sources: the caches stay
    (tmp_path / "cli.py").write_text("print('no kernel depends on this file')\n")
    assert not refresh_kernel_cache(tmp_path)
    assert cached.exists()

    for edited, text in (("consts.py", "X = 2\n"), ("sub/callee.py", "def g():\n    return 3\n")):
        cached.write_bytes(b"index")
        assert not refresh_kernel_cache(tmp_path)
        (tmp_path / edited).write_text(text)
        assert refresh_kernel_cache(tmp_path), edited
        assert not cached.exists() and not (cached.parent / "callee.g-1.py311.1.nbc").exists()
        assert pyc.exists() and (tmp_path / "kernels.py").exists()


def test_a_tree_it_cannot_write_or_a_user_cache_folder_is_left_alone(tmp_path, monkeypatch):
    cached = _tree(tmp_path)
    (tmp_path / "__pycache__").write_text("a file where the stamp's folder would go")
    assert not refresh_kernel_cache(tmp_path)
    assert cached.exists()
    (tmp_path / "__pycache__").unlink()
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert not refresh_kernel_cache(tmp_path)
    assert cached.exists() and not (tmp_path / "__pycache__").exists()


def test_unchanged_files_are_trusted_by_size_and_time_and_an_edit_is_still_seen(tmp_path,
                                                                            monkeypatch):
    """Outside the racy window (here shrunk to 0 s: a test cannot date a change time back),
    an import reads no file (the digest is not computed); an edit of the same size is seen,
    also when the modification time is put back (a copy with ``cp -p``); a file changed
    within the window is checked by content; a vanished file is no error."""
    import os

    from smpc_gym import kernel_cache

    cached = _tree(tmp_path)
    monkeypatch.setattr(kernel_cache, "RACY", 0.0)
    assert refresh_kernel_cache(tmp_path)
    cached.write_bytes(b"index")
    real = kernel_cache.sources_digest
    calls = []
    monkeypatch.setattr(kernel_cache, "sources_digest",
                        lambda root: calls.append(root) or real(root))
    assert not refresh_kernel_cache(tmp_path)
    assert calls == [] and cached.exists()

    consts = tmp_path / "consts.py"
    before = consts.stat()
    consts.write_text("X = 7\n")  # the same size, the old modification time put back
    os.utime(consts, ns=(before.st_atime_ns, before.st_mtime_ns))
    assert refresh_kernel_cache(tmp_path) and not cached.exists()
    assert len(calls) == 1

    cached.write_bytes(b"index")
    monkeypatch.setattr(kernel_cache, "RACY", 2.0)
    consts.write_text("X = 8\n")  # just now: racy, so read whatever its time stamps say
    assert kernel_cache.stat_signature(tmp_path) == ""
    assert refresh_kernel_cache(tmp_path) and not cached.exists()

    (tmp_path / "gone.py").symlink_to(tmp_path / "nowhere.py")  # a dangling link
    assert kernel_cache.stat_signature(tmp_path) == ""
    assert not refresh_kernel_cache(tmp_path)
