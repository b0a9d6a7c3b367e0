"""How often repeated `decalbench paper` runs agree: one line per run folder with each claim's
verdict and deciding estimate, then per claim how many runs gave each verdict and whether any two
runs gave opposite verdicts (supported vs not supported).

    python scripts/verdict_stability.py FOLDER...

Reads each folder's claims.json: the list written before verdicts had intervals (estimate parsed
from the evidence text), or the {"protocol", "claims"} document with statistics and intervals.
"""
from __future__ import annotations

import json
import re
import sys
from collections import Counter
from pathlib import Path


def read(folder: Path) -> list[dict]:
    doc = json.loads((folder / "claims.json").read_text())
    claims = doc["claims"] if isinstance(doc, dict) else doc
    out = []
    for c in claims:
        stats = c.get("statistics")
        if stats:
            s = stats[0]
            est = f"{s['value']:.2f} [{s['lo']:.2f}, {s['hi']:.2f}] ({s['rounds']} rounds)"
        else:  # the old text: the first "N.NNx" (claim 1, 2) or "^N.NN" (claim 3)
            m = re.search(r"(\d+\.\d+)x at size [\d.]+ -> (\d+\.\d+)x", c["evidence"])
            if m:
                est = f"{float(m.group(2)) / float(m.group(1)):.2f} (growth, no interval)"
            else:
                m = re.search(r"\^(\d+\.\d+)|(\d+\.\d+)x", c["evidence"])
                est = f"{m.group(1) or m.group(2)} (no interval)" if m else "-"
        out.append({"verdict": c["verdict"], "estimate": est})
    return out


def main(argv: list[str]) -> int:
    runs = {a: read(Path(a)) for a in argv}
    n = max(len(v) for v in runs.values())
    for name, cl in runs.items():
        print(name + ": " + "; ".join(f"{i + 1}: {c['verdict']} {c['estimate']}" for i, c in enumerate(cl)))
    for i in range(n):
        v = Counter(cl[i]["verdict"] for cl in runs.values() if len(cl) > i)
        opposite = v["supported"] > 0 and v["not supported"] > 0
        seq = [cl[i]["verdict"] for cl in runs.values() if len(cl) > i]
        flips = sum(1 for a, b in zip(seq, seq[1:]) if {a, b} == {"supported", "not supported"})
        print(f"claim {i + 1}: " + ", ".join(f"{k} {m}/{sum(v.values())}" for k, m in v.most_common())
              + f"; opposite verdicts among the runs: {'yes' if opposite else 'no'}; "
                f"consecutive pairs with opposite verdicts: {flips}/{len(seq) - 1}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
