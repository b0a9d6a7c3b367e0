"""`decalbench slurm SPEC --shards N`: a sweep on a Slurm cluster. Writes an sbatch job array
(one task per shard, each `decalbench sweep SPEC --shard ID+1/N --out DIR/shard-ID`) and a
merge job that runs once every task succeeded (`--dependency=afterok:<array job>`), merging the
shards into DIR; `--submit` submits both.

The scripts name this interpreter and this harness by absolute path, and the spec and DIR too:
a job runs on a compute node that shares the file system but not the submitting shell."""
from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
from pathlib import Path

from harness.sweep.spec import SweepError

SCRIPTS = "slurm"  # the scripts and the jobs' logs, under DIR
_TIME = re.compile(r"^(\d+-)?\d+(:\d{1,2}){0,2}$")


def _spec_arg(text: str) -> str:
    """The spec as an absolute path (a shipped name resolved), keeping a `#SECTION`."""
    from harness.sweep.spec import resolve_spec_path
    section = None
    if "#" in text and not Path(text).exists():
        text, section = text.rsplit("#", 1)
    p = resolve_spec_path(text).resolve()
    return str(p) + (f"#{section}" if section else "")


def _check(a):
    if a.shards < 1:
        raise SweepError(f"--shards {a.shards}: must be >= 1")
    if a.time is not None:
        if not _TIME.match(a.time):
            raise SweepError(f"--time {a.time!r}: expected HH:MM:SS, MM:SS, MM or D-HH:MM:SS")
        fields = [int(v) for v in re.split(r"[-:]", a.time)]
        # with a day: D-HH[:MM[:SS]]; without: MM, MM:SS or HH:MM:SS. Only the first field may exceed 59.
        limits = ([24, 60, 60][:len(fields) - 1] if "-" in a.time else {1: [], 2: [60], 3: [60, 60]}[len(fields)])
        if any(v >= lim for v, lim in zip(fields[1:], limits)):
            raise SweepError(f"--time {a.time}: hours must be < 24 after a day, minutes and seconds < 60")
    for flag in ("partition", "gres"):
        v = getattr(a, flag)
        if v is not None and (not v or any(c.isspace() for c in v)):
            raise SweepError(f"--{flag} {v!r}: expected one word, e.g. {'gpu' if flag == 'partition' else 'gpu:1'}")


def write_scripts(a, spec, spec_arg: str, out: Path) -> tuple[Path, Path]:
    """(array script, merge script) under out/slurm."""
    from harness.sweep.shards import package_root
    d = out / SCRIPTS
    d.mkdir(parents=True, exist_ok=True)
    q = shlex.quote
    py = f"{q(sys.executable)} -m harness.cli"
    root = package_root()
    common = [f"#SBATCH --partition={a.partition}"] if a.partition else []
    if a.time:
        common.append(f"#SBATCH --time={a.time}")
    n = a.shards
    extra = "".join(f" --{k} {q(str(getattr(a, k)))}" for k in ("rounds", "frames", "devices")
                    if getattr(a, k, None) is not None)
    head = ["#!/bin/bash", f"# written by `decalbench slurm` for sweep {spec.name}: {n} shard(s) into {out}"]
    env = ["set -eu", f"export PYTHONPATH={q(root)}${{PYTHONPATH:+:$PYTHONPATH}}"]
    array = head + [f"#SBATCH --job-name=decalbench-{spec.name}", f"#SBATCH --array=0-{n - 1}",
                    f"#SBATCH --output={d}/shard-%a.log"] + common
    if a.gres:
        array.append(f"#SBATCH --gres={a.gres}")
    array += env + ["ID=$SLURM_ARRAY_TASK_ID",
                    f"exec {py} sweep {q(spec_arg)} --shard $((ID + 1))/{n} --out {q(str(out))}/shard-$ID "
                    f"--no-progress --no-plots{extra}"]
    merge = head + [f"#SBATCH --job-name=decalbench-{spec.name}-merge", f"#SBATCH --output={d}/merge.log"] + common
    merge += env + ["dirs=()", f"for i in $(seq 0 {n - 1}); do dirs+=({q(str(out))}/shard-$i); done",
                    f'exec {py} merge {q(str(out))} "${{dirs[@]}}"']
    paths = d / "sweep.sbatch", d / "merge.sbatch"
    for path, lines in zip(paths, (array, merge)):
        path.write_text("\n".join(lines) + "\n")
        path.chmod(0o755)
    return paths


def _sbatch(args: list[str]) -> str:
    """Submit; the job id from `sbatch --parsable` (`ID` or `ID;CLUSTER`)."""
    try:
        r = subprocess.run(["sbatch", "--parsable", *args], capture_output=True, text=True)
    except FileNotFoundError:
        raise SweepError("--submit: sbatch not found: is this a Slurm login node? (without --submit the "
                         "scripts are only written)") from None
    if r.returncode != 0:
        msg = " ".join((r.stderr or r.stdout).split()) or f"exit {r.returncode}"
        raise SweepError(f"sbatch {' '.join(args)}: {msg}")
    jid = r.stdout.strip().split(";", 1)[0]
    if not jid.isdigit():
        raise SweepError(f"sbatch {' '.join(args)}: expected a job id, got {r.stdout.strip()!r}")
    return jid


def cmd_slurm(a) -> int:
    from harness.files import check_output_path
    from harness.sweep import load_spec
    from harness.sweep.merge import check_merge_target
    _check(a)
    spec = load_spec(a.spec)
    for k in ("rounds", "frames"):
        v = getattr(a, k)
        if v is not None:  # checked by its declaration as it was parsed
            spec.protocol[k] = v
    out = (Path(a.out) if a.out else Path("out") / f"sweep-{spec.name}").absolute()
    check_output_path(out, "--out", folder=True)
    check_merge_target(out)
    n_points = len(spec.points())
    if a.shards > n_points:  # a shard without points is a job that measures nothing
        raise SweepError(f"--shards {a.shards}: the sweep has {n_points} point(s): at most {n_points} shards")
    sweep_script, merge_script = write_scripts(a, spec, _spec_arg(a.spec), out)
    if not a.submit:
        print(f"wrote {sweep_script} (job array of {a.shards} shard(s)) and {merge_script}")
        print("submit with:")
        print(f"  jid=$(sbatch --parsable {shlex.quote(str(sweep_script))})")
        print(f"  sbatch --dependency=afterok:${{jid%%;*}} --kill-on-invalid-dep=yes {shlex.quote(str(merge_script))}")
        return 0
    jid = _sbatch([str(sweep_script)])
    mid = _sbatch([f"--dependency=afterok:{jid}", "--kill-on-invalid-dep=yes", str(merge_script)])
    print(f"sweep job {jid} (array 0-{a.shards - 1}), merge job {mid} -> {out}")
    print(f"logs in {out / SCRIPTS}; `squeue -j {jid},{mid}` shows them")
    return 0


def add_cli(subparsers) -> argparse.ArgumentParser:
    from harness import config
    p = subparsers.add_parser("slurm", help="a sweep as a Slurm job array (one task per shard) and a merge job")
    p.add_argument("spec", help="sweep spec (.toml), or the name of one in harness/specs")
    p.add_argument("--shards", type=int, required=True, help="number of shards (array tasks)")
    p.add_argument("--partition", default=None, help="Slurm partition (default: the cluster's)")
    p.add_argument("--gres", default=None, help="generic resources per task, e.g. gpu:1")
    p.add_argument("--time", default=None, metavar="HH:MM:SS", help="time limit per task")
    p.add_argument("--out", default=None, help="folder of the shards (DIR/shard-ID) and the merged result "
                                               "(default out/sweep-NAME)")
    config.add_overrides(p, ("rounds", "frames"), "the spec's")
    p.add_argument("--devices", default=None, metavar="all|LIST",
                   help="per task, one worker per Vulkan device of its node (nodes with several GPUs)")
    p.add_argument("--submit", action="store_true", help="submit both jobs with sbatch and print their ids")
    p.set_defaults(fn=cmd_slurm)
    return p
