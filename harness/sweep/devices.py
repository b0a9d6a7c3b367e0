"""`decalbench sweep --devices`: one worker process per device, each running one shard
(harness/sweep/shards.py) into its own folder, then the folders merged into --out. Above both
shards and merge, which it uses, so neither imports the other."""
from __future__ import annotations

import signal
import subprocess
import threading
from pathlib import Path

from .merge import check_merge_target, merge
from .shards import (assign_shards, device_selector, package_env, parse_shard, pick_devices, shard_text,
                     worker_folder, worker_command)
from .spec import Spec, SweepError


def sweep_on_devices(a, spec: Spec, out: Path, make_plots: bool = True, log=print) -> Path:
    """`decalbench sweep --devices`: the workers, then their folders merged into `out`."""
    from harness import gpu

    from .lock import FolderLock
    if a.device:
        raise SweepError("--device and --devices: give one (--devices takes indices or name substrings)")
    shard = parse_shard(a.shard) if a.shard else None
    names = [d.name for d in gpu.list_devices()]
    indices = pick_devices(a.devices, names)
    plan = assign_shards(indices, shard)
    out.mkdir(parents=True, exist_ok=True)
    with FolderLock(out, log=log):
        check_merge_target(out)
        log(f"sweep {spec.name}{' shard ' + shard_text(shard) if shard else ''}: {len(plan)} device worker(s): "
            + "; ".join(f"{names[i]} (#{i}) -> {worker_folder(out, s).name}" for i, s in plan))
        procs = []
        for i, s in plan:
            cmd = worker_command(a, s, device_selector(i, names), worker_folder(out, s))
            p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=package_env(),
                                 preexec_fn=_die_with_parent)
            t = threading.Thread(target=_relay, args=(p.stdout, f"[#{i} {shard_text(s)}] ", log), daemon=True)
            t.start()
            procs.append((i, s, p, t))
        try:
            for _, _, p, t in procs:
                p.wait()
                t.join()
        except KeyboardInterrupt:  # pass the stop on (a `kill` reaches the parent alone): they commit and stop
            for _, _, p, _ in procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
            for _, _, p, _ in procs:
                p.wait()
            raise
        failed = [f"#{i} {names[i]!r} (shard {shard_text(s)}, exit {p.returncode})" for i, s, p, _ in procs
                  if p.returncode != 0]
        folders = [worker_folder(out, s) for _, s, _, _ in procs if (worker_folder(out, s) / "run.json").exists()]
        path = None
        if folders:
            path = merge(out, folders, shard=shard, lock=False, log=log)
    if failed:
        raise SweepError(f"sweep {spec.name}: worker(s) failed: {'; '.join(failed)}"
                         + (f"; merged what the others measured into {out}" if path else ""))
    if make_plots:
        from harness import plots
        plots.plots_after(out, log)
    return path


def _die_with_parent():
    """In a worker, before it runs: SIGTERM when the parent dies, so a killed parent never leaves a
    worker measuring on its own (Linux; elsewhere the worker ends when its output pipe closes)."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def _relay(stream, prefix: str, log):
    for line in stream:
        log(prefix + line.rstrip("\n"))
