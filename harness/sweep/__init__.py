"""Sweeps: a TOML spec -> the cartesian product of its axes, measured in interleaved rounds
inside one Vulkan context, written as tidy tables that survive an interrupted run.

Spec (TOML, or the same as a dict):

    name = "decal-count"                  # optional
    [protocol]                            # all optional (defaults, bounds: docs/specs.md)
    warmup = 1                            # frames rendered before each measured batch (the minimum
                                          # when warmup_tol > 0)
    warmup_tol = 0.05                     # warm up until 4 frames agree within 5 % (0: fixed count)
    warmup_ms = 250                       # ... and at least this much GPU time has passed
    warmup_max_s = 2.0                    # ... giving up (recorded: warmup_unconverged) after this
    max_point_s = 4.0                     # fewer measured frames (>= 3) past this GPU time
    calibrate = false                     # device calibration into run.json (GPU runs)
    frames = 10                           # measured frames per point and round
    rounds = 3                            # every point once per round, rounds interleaved
    error = true                          # image error against the brute-force reference
    counters = true                       # work counters (one untimed render per point)
    max_reference_work = 2e9              # pixels x items above which the reference is skipped
    max_work = 1e12                       # brute-force points above this are skipped (status row)
    [fixed]                               # any axis key with one value
    scene = "floor"
    resolution = "320x180"
    [axes]                                # any axis key with a list of values
    decals = [10, 100, 1000]
    decal_technique = ["brute-force", "deferred-decals"]
    [decal_params.ray-query]              # optional technique parameters, by technique name
    k = 8
    [light_params.clustered]
    tile = 16
    capacity = [16, 64, 512]              # a list: this parameter is an axis, for this technique only
    [decal_axes.deferred-decals]          # optional extra axes swept only with that decal technique
    depth_format = ["d32", "d24s8", "d16"]
    [light_axes.light-volumes]            # ... or with that light technique
    tau = [0.02, 0.005]

Files in the output folder (the layout is run.json's `schema`, harness.sweep.state.RESULTS_SCHEMA):
    samples.csv   raw GPU times: point_id, round, frame, pass, ms (appended as points finish)
    results.csv   tidy: one row per point x pass: the point's axes, status, the timing statistics,
                  image errors, set-up, warm-up and code version, where it ran (rewritten as
                  points finish)
    stats.csv     long-form: one row per point x stat: point_id, kind, stat, value; kind is
                  `counters` (candidates, true overlaps, false positives, invocations) or
                  `decals` / `lights` (that technique's own Technique.stats()) (harness.point_stats;
                  rewritten with results.csv)
    points.jsonl  per point: status, work counters and stats, error metrics, set-up and warm-up
                  (appended; results.csv and stats.csv are derived from it and samples.csv)
    done.jsonl    (point_id, round) pairs whose samples are complete (appended)
    run.json      results schema, device, driver, Vulkan version, commit, date, the spec
A folder of an older schema (stats as columns of results.csv) is read as it is, and a resume or a
merge writes it in the current layout; `decalbench migrate FOLDER` converts it in place.
"""
from __future__ import annotations

from .points import _frame_config, brute_force_work, git_commit, scene_spec, why_not  # noqa: F401
from .runner import _run_task, add_cli, cmd_sweep, measure_point_metrics, run_sweep  # noqa: F401
from .spec import (AXES, PROTOCOL, SPECS_DIR, TOP_KEYS, Spec, SweepError, load_spec,  # noqa: F401
                   parse_spec, point_id, resolve_spec_path)
from .spec import ERROR_COLUMNS, STAT_COLUMNS  # noqa: F401
from .state import State, build_results, build_stats, point_columns, write_results, write_tables  # noqa: F401
from harness.config import CONFIG_KEYS  # noqa: F401
