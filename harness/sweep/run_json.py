"""An output folder's run.json, read by the sweep that writes it (harness/sweep/runner.py) and by
the merge that combines folders (harness/sweep/merge.py): below both, so neither imports the other."""
from __future__ import annotations

import json
from pathlib import Path

from .spec import SweepError


def read_run_json(path: Path) -> dict:
    """The run.json of an output folder ({} when there is none). Anything but a JSON object is
    not this tool's file: it is neither read nor overwritten."""
    if not path.exists():
        return {}
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        what = f"invalid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
    except UnicodeDecodeError:
        what = "not text"
    except OSError as exc:
        what = f"unreadable: {exc.strerror}"
    else:
        if isinstance(doc, dict):
            return doc
        what = f"a JSON {type(doc).__name__}"
    raise SweepError(f"{path}: not a JSON object ({what}): is this a sweep folder? move the file away "
                     f"or use another --out")
