"""What the results-folder tests share: the smallest sweep that writes a whole folder (two
points, two rounds, no error images or counters) and the environment of a subprocess that runs
this checkout's command line."""
import os
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TINY = {
    "name": "tiny",
    "protocol": {"warmup": 1, "frames": 2, "rounds": 2, "error": False, "counters": False},
    "fixed": {"resolution": "32x18", "lights": 0, "light_technique": "none"},
    "axes": {"decals": [3, 12]},
}


def cli_env() -> dict:
    """This checkout first on the path; validation off: these subprocesses test the command line
    and the folder, not the shaders (the in-process tests run them validated)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["DECALBENCH_VALIDATION"] = "0"
    return env
