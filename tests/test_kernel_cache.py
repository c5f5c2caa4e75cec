"""The package's numba cache follows its sources: an edit of a file that uses numba drops the
cached kernels (numba itself only notices edits of the kernel's own file)."""

from __future__ import annotations

from pathlib import Path

from smpc_gym.kernel_cache import STAMP, refresh_kernel_cache


def _tree(root: Path) -> tuple[Path, Path]:
    (root / "sub" / "__pycache__").mkdir(parents=True)
    (root / "kernels.py").write_text("from numba import njit\n\n\n@njit\ndef f():\n    return 1\n")
    (root / "sub" / "callee.py").write_text("import numba\n\n\ndef g():\n    return 2\n")
    (root / "cli.py").write_text("print('no kernels here')\n")
    cached = root / "sub" / "__pycache__" / "callee.g-1.py311.nbi"
    cached.write_bytes(b"index")
    return cached, root / "sub" / "__pycache__" / "kept.cpython-311.pyc"


def test_an_edit_of_a_file_using_numba_drops_the_cached_kernels_and_nothing_else(tmp_path):
    cached, pyc = _tree(tmp_path)
    pyc.write_bytes(b"bytecode")
    assert refresh_kernel_cache(tmp_path)  # no stamp yet: caches of unknown sources go
    assert not cached.exists() and pyc.exists()
    assert (tmp_path / "__pycache__" / STAMP).is_file()

    cached.write_bytes(b"index")
    (cached.parent / "callee.g-1.py311.1.nbc").write_bytes(b"code")
    assert not refresh_kernel_cache(tmp_path)  # same sources: the caches stay
    assert cached.exists()

    (tmp_path / "cli.py").write_text("print('still no kernels')\n")  # no kernel changes
    assert not refresh_kernel_cache(tmp_path)
    assert cached.exists()

    (tmp_path / "sub" / "callee.py").write_text("import numba\n\n\ndef g():\n    return 3\n")
    assert refresh_kernel_cache(tmp_path)
    assert not cached.exists() and not (cached.parent / "callee.g-1.py311.1.nbc").exists()
    assert pyc.exists() and (tmp_path / "kernels.py").exists()
    assert not refresh_kernel_cache(tmp_path)


def test_a_tree_it_cannot_write_is_left_alone(tmp_path):
    cached, _ = _tree(tmp_path)
    (tmp_path / "__pycache__").write_text("a file where the stamp's folder would go")
    assert not refresh_kernel_cache(tmp_path)
    assert cached.exists() and (tmp_path / "kernels.py").exists()
