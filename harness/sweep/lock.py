"""One run per results folder: the lock file `sweep.lock` and the checks that readers make."""
from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import socket
import subprocess
from pathlib import Path

from .spec import SweepError

try:
    import fcntl
except ImportError:  # no advisory locks: the owner's pid and host alone decide
    fcntl = None


LOCK_NAME = "sweep.lock"


class FolderLock:
    """An exclusive lock on a results folder for the whole of a run: the file `sweep.lock` holds
    the owner's pid and host (JSON). Two runs appending to one folder interleave their samples
    and commits, so a second run is refused. The file is also held by an advisory lock (flock),
    which the kernel drops when the owner dies: a lock file left by a run that was killed is
    taken over, once its pid is confirmed gone on this host. A lock of another host cannot be
    checked from here and is never taken over."""

    def __init__(self, out: Path, log=print):
        self.path = Path(out) / LOCK_NAME
        self.log = log
        self.fd: int | None = None

    def __enter__(self):
        self.acquire()
        return self

    def __exit__(self, *exc):
        self.release()

    def acquire(self):
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        if os.environ.get("SLURM_JOB_ID"):  # lets a task on another node tell a dead job's lock
            me["slurm_job"] = os.environ["SLURM_JOB_ID"]
        for _ in range(10):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise SweepError(f"{self.path}: cannot create the lock file ({exc.strerror}); "
                                 "use another --out") from None
            held = False  # flock taken: the file is ours to remove if a stop comes before we return
            try:
                if fcntl is not None:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        held = True
                    except BlockingIOError:
                        raise SweepError(self._busy(_read_owner(fd), "another sweep")) from None
                    except OSError:
                        pass  # a file system without flock: the recorded pid and host decide
                try:  # the owner that released it may have removed the file meanwhile: lock the new one
                    if os.fstat(fd).st_ino != os.stat(self.path).st_ino:
                        continue
                except FileNotFoundError:
                    continue
                owner = _read_owner(fd)
                if owner is not None:
                    if owner.get("unreadable"):
                        raise SweepError(f"{self.path}: a lock file that cannot be read: if no sweep writes to "
                                         f"{self.path.parent}, delete it")
                    if owner.get("host") != me["host"]:
                        if not _slurm_job_over(owner.get("slurm_job")):
                            raise SweepError(self._busy(owner, "a sweep on another host")
                                             + f"; if that run is over, delete {self.path}")
                        gone = f"its Slurm job {owner['slurm_job']} is over"
                    elif _pid_alive(owner.get("pid")):
                        raise SweepError(self._busy(owner, "another sweep"))
                    else:
                        gone = "that process is gone"
                    self.log(f"{self.path}: stale lock of pid {owner.get('pid')} on {owner.get('host')} "
                             f"(since {owner.get('started', '?')}; {gone}): taken over")
                try:
                    os.ftruncate(fd, 0)
                    os.lseek(fd, 0, os.SEEK_SET)
                    os.write(fd, (json.dumps(me) + "\n").encode())
                    os.fsync(fd)
                except OSError as exc:  # a full disk: leave no empty lock file behind
                    _unlink_quietly(self.path)
                    raise SweepError(f"{self.path}: cannot write the lock file ({exc.strerror}); "
                                     "free some space or use another --out") from None
                self.fd, fd = fd, None
                return
            except KeyboardInterrupt:  # a stop while taking the lock leaves no lock behind
                if held:
                    _unlink_quietly(self.path)
                raise
            finally:
                if fd is not None:
                    os.close(fd)
        raise SweepError(f"{self.path}: could not take the lock (removed and recreated while trying); try again")

    def release(self):
        if self.fd is None:
            return
        try:  # remove while still holding it: a run that opened the old file sees it gone and retries
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)
        self.fd = None

    def _busy(self, owner, who):
        if owner is None or owner.get("unreadable"):  # locked a moment ago, its owner not written yet
            whose = "starting"
        else:
            since = f", since {owner['started']}" if owner.get("started") else ""
            whose = f"pid {owner.get('pid', '?')} on {owner.get('host', '?')}{since}"
        return (f"{self.path.parent}: in use by {who} ({whose}; lock {self.path}): "
                "wait for it to finish or use another --out")


def _read_owner(fd: int) -> dict | None:
    """The owner recorded in a lock file; None when it is empty (free). Content that is not an
    owner record is {"unreadable": True}: reported, never taken over."""
    os.lseek(fd, 0, os.SEEK_SET)
    data = os.read(fd, 4096)
    if not data.strip():
        return None
    try:
        rec = json.loads(data)
    except ValueError:
        rec = None
    if not isinstance(rec, dict) or "pid" not in rec or "host" not in rec:
        return {"unreadable": True}
    return rec


def _pid_alive(pid) -> bool:
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0:
        return True  # not a pid we can check: assume it runs
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    try:  # a killed process its parent has not reaped yet is gone too
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def check_not_in_use(folder: Path):
    """For readers (merge, plot, report): refuse a folder a live sweep is writing, without
    creating or changing anything in it (it may be read-only, or someone else's)."""
    path = Path(folder) / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return
    except OSError:
        return  # an unreadable lock file: the folder's own files will say what is wrong
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                raise SweepError(f"{folder}: in use by a sweep (lock {path}): wait for it to finish") from None
            except OSError:
                pass
            else:
                return  # nobody holds it: a lock file a killed run left
        owner = _read_owner(fd)
        if owner and not owner.get("unreadable") and owner.get("host") == socket.gethostname() \
                and _pid_alive(owner.get("pid")) and owner.get("pid") != os.getpid():
            raise SweepError(f"{folder}: in use by a sweep (pid {owner['pid']}; lock {path}): wait for it to finish")
    finally:
        os.close(fd)


def _slurm_job_over(job) -> bool:
    """Whether Slurm says job `job` no longer runs (False when that cannot be asked here)."""
    if not job or not shutil.which("squeue"):
        return False
    try:
        r = subprocess.run(["squeue", "-h", "-j", str(job), "-o", "%T"], capture_output=True, text=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return False
    state = r.stdout.strip()
    if r.returncode == 0 and state:
        return state not in ("RUNNING", "PENDING", "COMPLETING", "CONFIGURING", "SUSPENDED", "REQUEUED",
                             "RESIZING", "SIGNALING", "STAGE_OUT")
    return "Invalid job id" in r.stderr or (r.returncode == 0 and not state)


def _unlink_quietly(path: Path):
    try:
        os.unlink(path)
    except OSError:
        pass
