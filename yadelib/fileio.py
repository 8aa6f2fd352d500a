"""Atomic file writes (a result is either whole or absent, never half-written), the output
folder check every command makes before any work, and the output folder's lock."""
import fcntl
import os
import tempfile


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


WRITTEN_BY_HAND = "<!-- written by hand from here on: kept when the page above is made again -->"
"""The line after which a generated report page holds text written by hand (``write_report_page``)."""


def write_report_page(path, generated: str) -> None:
    """Write the generated page ``generated`` to ``path`` (atomically), keeping what the page
    already there holds from its ``WRITTEN_BY_HAND`` line on: a report's hand-written findings
    survive the benchmark that makes the page again."""
    path = os.fspath(path)
    kept = ""
    if os.path.exists(path):
        with open(path, encoding="utf-8") as fh:
            old = fh.read()
        k = old.find(WRITTEN_BY_HAND)
        if k >= 0:
            kept = "\n" + old[k:]
    atomic_write(path, generated.rstrip("\n") + "\n" + kept if kept else generated)


class OutputFolderError(Exception):
    """An output folder that cannot be used (the message names the path and why)."""


def prepare_output_folder(path, what="--out") -> str:
    """Check that ``path`` can hold results and create it, before any work; returns its
    absolute path.  Raises :class:`OutputFolderError` naming ``what`` and the path when it is
    (or lies under) a file, cannot be created, or cannot be written to (checked by creating
    and removing a probe file, so that it also holds for root and read-only file systems)."""
    if path is None or not os.fspath(path).strip():
        raise OutputFolderError(f"{what}: an output folder is needed")
    path = os.path.abspath(os.fspath(path))
    probe = path
    while True:  # the nearest existing ancestor (or the path itself) must be a folder
        if os.path.lexists(probe):
            if not os.path.isdir(probe):
                where = "is a file" if probe == path else f"lies under {probe}, which is a file"
                raise OutputFolderError(f"{what}: {path} {where}, not a folder")
            break
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    try:
        os.makedirs(path, exist_ok=True)
        fd, name = tempfile.mkstemp(dir=path, prefix=".write_probe.")
        os.close(fd)
        os.remove(name)
    except OSError as exc:
        raise OutputFolderError(f"{what}: cannot write to {path}: {exc.strerror or exc}") from None
    return path


LOCK_NAME = "run.lock"
_held = {}  # absolute lock path -> [file descriptor, count] for the locks this process holds


class OutputLock:
    """An exclusive lock on an output folder: ``OUT/run.lock`` holds the PID of its writer.

    Taken atomically with ``flock`` on the lock file: the kernel drops it when its process
    dies, so a lock left by a killed run (its PID dead) is taken over, and a second writer
    while the first runs is refused with :class:`OutputFolderError` naming the running PID.
    Re-entrant within one process (a command and the run it starts may both take it).
    Use as a context manager, or ``acquire()`` / ``release()``; released, the file is removed."""

    def __init__(self, folder, what="--out"):
        self.folder = os.path.abspath(os.fspath(folder))
        self.path = os.path.join(self.folder, LOCK_NAME)
        self.what = what
        self.held = False
        self.stale_pid = None  # the dead writer whose lock was taken over, if any

    def acquire(self):
        if self.held:
            return self
        if self.path in _held:
            _held[self.path][1] += 1
            self.held = True
            return self
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _read_pid(fd)
                os.close(fd)
                who = f"process {pid}" if pid else "another process"
                raise OutputFolderError(f"{self.what}: {self.folder} is in use by {who} (running, lock file "
                                        f"{self.path}); wait for it to end or choose another folder") from None
            try:  # the file may have been removed by its last holder between open and flock
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self.stale_pid = _read_pid(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        os.fsync(fd)
        _held[self.path] = [fd, 1]
        self.held = True
        return self

    def release(self):
        if not self.held:
            return
        self.held = False
        entry = _held[self.path]
        entry[1] -= 1
        if entry[1] == 0:
            del _held[self.path]
            try:
                os.remove(self.path)  # while still locked: a waiting writer re-checks the inode
            finally:
                os.close(entry[0])

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()

    def __del__(self):
        try:
            self.release()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _read_pid(fd):
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


def prepare_and_lock(path, what="--out") -> OutputLock:
    """:func:`prepare_output_folder` then take its :class:`OutputLock` (returned, held)."""
    return OutputLock(prepare_output_folder(path, what), what).acquire()
