"""exo_ilc.io.atomic: atomic writes (mode, the old file on error, what they refuse)."""

import os
import stat

import pytest

from exo_ilc.io import atomic_write_bytes


def test_atomic_write_respects_the_umask(tmp_path):
    """Files are written with the umask's permissions (0644 under 022), not always 0600."""
    old = os.umask(0o022)
    try:
        path = atomic_write_bytes(tmp_path / "a.txt", b"x")
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        os.umask(0o077)
        path = atomic_write_bytes(tmp_path / "b.txt", b"x")
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_atomic_write_keeps_the_old_file_on_error(tmp_path):
    """A failed write leaves the old file and no temporary file."""
    path = atomic_write_bytes(tmp_path / "a.txt", b"old")
    with pytest.raises(TypeError):
        atomic_write_bytes(path, "not bytes")  # type: ignore[arg-type]
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]  # no temporary left behind


def test_atomic_write_never_replaces_a_device(tmp_path):
    """Anything that is not a regular file is refused, so that (as root) a write to /dev/full
    cannot replace the device with a file (checked on a FIFO, which is safe to break)."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(FileExistsError, match="not a regular file"):
        atomic_write_bytes(fifo, b"x")
    assert fifo.is_fifo()
    with pytest.raises(FileExistsError):
        atomic_write_bytes(tmp_path, b"x")  # a folder
