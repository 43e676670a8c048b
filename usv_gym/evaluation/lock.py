"""Exclusive use of one output directory by one evaluation (:class:`OutputLock`)."""

from __future__ import annotations

import os
from pathlib import Path

from usv_gym.cli import UsageError

__all__ = ["LOCK_NAME", "OutputLock"]

LOCK_NAME = ".evaluate.lock"  # in the output directory, held (flock) by the running evaluation, holds its PID


class OutputLock:
    """Exclusive use of one --out directory: the file ``<out>/.evaluate.lock`` holds the PID of the evaluation
    writing there, under an advisory ``fcntl.flock``. The kernel drops the lock when its process dies (even by
    SIGKILL), so a lock file left behind is stale and simply taken over; a live one makes a second evaluation
    into the same --out refuse. Without fcntl (Windows) the file is created with O_CREAT|O_EXCL and a lock
    whose PID no longer runs is taken over."""

    def __init__(self, out: Path):
        self.out, self.path, self.fd, self.stale_pid = Path(out), Path(out) / LOCK_NAME, None, None

    def _busy(self, pid) -> UsageError:
        return UsageError(
            f"--out {self.out} is in use by another evaluation (PID {pid if pid else 'unknown'}, lock file "
            f"{self.path}); wait for it to finish or choose another --out"
        )

    def _unwritable(self, exc: OSError) -> UsageError:
        return UsageError(f"--out {self.out} is not writable: {exc.strerror or exc}")

    @staticmethod
    def _pid_in(fd) -> int | None:
        try:
            text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
            return int(text) if text.isdigit() else None
        except OSError:
            return None

    def acquire(self) -> OutputLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            return self._acquire_exclusive()
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise self._unwritable(exc) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                pid = self._pid_in(fd)
                os.close(fd)
                raise self._busy(pid) from None
            try:  # the holder before us may have unlinked the file we opened: lock the one at the path
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        old = self._pid_in(fd)
        self.stale_pid = old if old != os.getpid() else None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            os.close(fd)
            raise self._unwritable(exc) from None
        self.fd = fd
        return self

    def _acquire_exclusive(self) -> OutputLock:  # pragma: no cover - exercised on Windows only
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                text = self.path.read_text(errors="replace").strip()
                pid = int(text) if text.isdigit() else None
                try:
                    if pid is None:
                        raise ProcessLookupError
                    os.kill(pid, 0)
                except OSError:  # no such process (or no PID in the file): stale
                    self.stale_pid = pid
                    self.path.unlink(missing_ok=True)
                    continue
                raise self._busy(pid) from None
            except OSError as exc:
                raise self._unwritable(exc) from None
            os.write(fd, f"{os.getpid()}\n".encode())
            self.fd = fd
            return self
        raise self._busy(None)

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)  # while still holding it: the next one locks a fresh file
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None
