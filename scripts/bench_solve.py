"""Solve-time benchmark of the nine paper cases on both engines, measured in one run.

For each engine and case: solve time, solver iterations, cost-and-gradient
evaluations, milliseconds per evaluation, and the share of the solve spent
simulating, computing derivatives, and in the solver (with Python glue).
Then the median solve time per engine and the Drake / MuJoCo ratio.
"""

import drake_cito  # noqa: F401, I001  (first: it limits BLAS threads before numpy loads)

import argparse
import statistics
import tempfile
from pathlib import Path

from drake_cito.reproduce import BETAS, MODELS, run_cases, tables
from drake_cito.result import write_text
from drake_cito.settings import Settings


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--engines", nargs="+", default=["mujoco", "drake"])
    parser.add_argument("--workers", type=int, default=1,
                        help="parallel solves (1 gives undisturbed timings)")
    parser.add_argument("--output", default=None, help="keep the results here")
    args = parser.parse_args()
    out = Path(args.output or tempfile.mkdtemp(prefix="bench_solve_"))
    medians = {}
    for engine in args.engines:
        res = run_cases(engine=engine, output=out / engine, settings=Settings(),
                        workers=args.workers)
        print(f"\n{engine}: case, solve s, iterations, evaluations, ms/eval, "
              "sim %, derivatives %, solver %, position error m")
        for beta in BETAS:
            for model in MODELS:
                r = res[(model, beta)]
                sh = r["time_share"]
                print(f"  {model} beta={beta:g}: {r['solve_time_s']:7.1f} {r['iterations']:5d} "
                      f"{r['evaluations']:5d} {r['ms_per_evaluation']:7.1f} "
                      f"{100 * sh['simulation']:5.1f} {100 * sh['derivatives']:5.1f} "
                      f"{100 * sh['solver_and_python']:5.1f}  {r['position_error_m']:.4f}")
        md, table_csv = tables(res, engine)
        write_text(out / engine / "table.md", md)
        write_text(out / engine / "table.csv", table_csv)
        medians[engine] = statistics.median(r["solve_time_s"] for r in res.values())
        print(f"  median solve time: {medians[engine]:.1f} s")
    if {"drake", "mujoco"} <= set(medians):
        print(f"\nmedian solve time Drake / MuJoCo: {medians['drake'] / medians['mujoco']:.2f}")
    print(f"results in {out}")


if __name__ == "__main__":
    main()
