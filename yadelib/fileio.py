"""Atomic file writes: a result is either whole or absent, never half-written."""
import os


def atomic_write(path, data):
    """Write ``data`` (bytes or str) to ``path`` through a temporary file in the same folder,
    fsync, then rename over the target."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
