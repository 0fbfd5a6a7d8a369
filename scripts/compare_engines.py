"""Replay the nine paper cases in a Drake Simulator and in MuJoCo; write a table.

With --results DIR holding `drake-cito reproduce` output (one folder per case),
each case is replayed with `compare-engines`; a folder without results is
solved first on --engine. Writes DIR/engines.md and DIR/engines.csv.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import csv
import io
from pathlib import Path

from drake_cito.compare import compare
from drake_cito.reproduce import case_tasks, run_cases
from drake_cito.sweep import case_name
from drake_cito.result import write_text
from drake_cito.settings import Settings


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--results", required=True, help="reproduce output directory")
    parser.add_argument("--engine", choices=("drake", "mujoco"), default="drake",
                        help="engine to solve on when the results are missing")
    args = parser.parse_args()
    root = Path(args.results)
    cases = [(t.contact_model, t.beta, root / case_name(t, engine=args.engine, method="paper"))
             for t in case_tasks()]
    if not all((d / "result.json").is_file() for _, _, d in cases):
        run_cases(engine=args.engine, output=root, settings=Settings())
    rows = []
    for model, beta, d in cases:
        c = compare(d)
        e, x = c["engines"], c["execution"] or {}
        rows.append([model, f"{beta:g}", c["solved_on"], f"{c['replay_gap_m']:.2e}",
                     f"{c['replay_gap_state']:.2e} ({c['replay_gap_state_entry']})",
                     f"{c['engine_gap_m']:.4f}", f"{c['max_end_effector_gap_m']:.4f}",
                     f"{e['drake']['position_error_m']:.4f}",
                     f"{e['mujoco']['position_error_m']:.4f}",
                     str(e["drake"]["first_contact_time_s"]),
                     str(e["mujoco"]["first_contact_time_s"]),
                     f"{x.get('drake', {}).get('execution_error_m', float('nan')):.4f}",
                     f"{x.get('mujoco', {}).get('execution_error_m', float('nan')):.4f}"])
    head = ["model", "beta", "solved on", "replay gap cube [m]", "replay gap any state",
            "engine gap [m]", "max EE gap [m]", "pos. error Drake [m]",
            "pos. error MuJoCo [m]", "first contact Drake [s]", "first contact MuJoCo [s]",
            "execution error Drake [m]", "execution error MuJoCo [m]"]
    md = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    write_text(root / "engines.md", "\n".join(md) + "\n")
    buf = io.StringIO()
    csv.writer(buf).writerows([head, *rows])
    write_text(root / "engines.csv", buf.getvalue())
    print("\n".join(md))


if __name__ == "__main__":
    main()
