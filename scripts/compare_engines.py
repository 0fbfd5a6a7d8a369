"""Replay the nine paper cases in a Drake Simulator and in MuJoCo; write a table.

With --results DIR holding `drake-cito reproduce` output (one folder per case),
each case is replayed with `compare-engines`; a folder without results is
solved first on --engine. Writes DIR/engines.md and DIR/engines.csv.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import csv
from pathlib import Path

from drake_cito.compare import compare
from drake_cito.reproduce import BETAS, MODELS, run_cases
from drake_cito.result import write_text
from drake_cito.settings import Settings


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--results", required=True, help="reproduce output directory")
    parser.add_argument("--engine", choices=("drake", "mujoco"), default="drake",
                        help="engine to solve on when the results are missing")
    args = parser.parse_args()
    root = Path(args.results)
    cases = [(m, b, root / f"{m}_beta{b:g}") for b in BETAS for m in MODELS]
    if not all((d / "result.json").is_file() for _, _, d in cases):
        run_cases(engine=args.engine, output=root, settings=Settings())
    rows = []
    for model, beta, d in cases:
        c = compare(d)
        e = c["engines"]
        rows.append([model, f"{beta:g}", c["solved_on"], f"{c['replay_gap_m']:.2e}",
                     f"{c['engine_gap_m']:.4f}", f"{c['max_end_effector_gap_m']:.4f}",
                     f"{e['drake']['position_error_m']:.4f}",
                     f"{e['mujoco']['position_error_m']:.4f}",
                     str(e["drake"]["first_contact_time_s"]),
                     str(e["mujoco"]["first_contact_time_s"])])
    head = ["model", "beta", "solved on", "replay gap [m]", "engine gap [m]",
            "max EE gap [m]", "pos. error Drake [m]", "pos. error MuJoCo [m]",
            "first contact Drake [s]", "first contact MuJoCo [s]"]
    md = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    write_text(root / "engines.md", "\n".join(md) + "\n")
    with open(root / "engines.csv", "w", newline="") as f:
        csv.writer(f).writerows([head, *rows])
    print("\n".join(md))


if __name__ == "__main__":
    main()
