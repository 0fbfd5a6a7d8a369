"""Ipopt's exit codes against the installed solver's own wording of them.

Each case is a two-variable Rosenbrock problem that Ipopt ends in a known way; the code it
reports must carry, in solve._IPOPT_RETURNS, the wording IpoptSolverDetails gives for it
and the outcome that wording means. An off-by-one table (the Ipopt 3.12 numbering, without
3 = wall time exceeded) fails every case from code 3 on.
"""

import numpy as np
import pytest
from pydrake.solvers import IpoptSolver, MathematicalProgram, SolverOptions

from drake_cito.solve import _IPOPT_RETURNS, classify

# Skipped, visibly, by a Drake build without Ipopt (this project's wheel has it).
pytestmark = pytest.mark.skipif(not IpoptSolver().available(),
                                reason="Ipopt is not in this Drake build")

_LOOSE = {"tol": 1e-30, "acceptable_iter": 1, "acceptable_tol": 1e10,
          "acceptable_constr_viol_tol": 1e10, "acceptable_dual_inf_tol": 1e10,
          "acceptable_compl_inf_tol": 1e10}

CASES = [  # (Ipopt options, infeasible constraint added, expected code, our outcome)
    ({}, False, 0, "converged"),
    ({"max_iter": 1}, False, 1, "iteration_limit"),
    ({"max_cpu_time": 1e-9}, False, 2, "time_limit"),
    ({"max_wall_time": 1e-9}, False, 3, "time_limit"),
    (_LOOSE, False, 5, "converged"),
    ({}, True, 6, "failed"),
]


def _ipopt(options: dict, infeasible: bool):
    solver = IpoptSolver()
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    prog.AddCost((1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2)
    if infeasible:  # x0^2 + x1^2 + 1 <= 0 has no solution
        prog.AddConstraint(x[0] ** 2 + x[1] ** 2 + 1 <= 0)
    opts = SolverOptions()
    opts.SetOption(solver.solver_id(), "print_level", 0)
    for key, value in options.items():
        opts.SetOption(solver.solver_id(), key, value)
    return solver.Solve(prog, np.array([-1.2, 1.0]), opts).get_solver_details()


@pytest.mark.parametrize("options, infeasible, code, outcome", CASES)
def test_ipopt_codes_match_the_solvers_own_wording(options, infeasible, code, outcome):
    details = _ipopt(options, infeasible)
    assert details.status == code
    assert _IPOPT_RETURNS[details.status][0] == details.ConvertStatusToString()
    assert classify("ipopt", details.status) == outcome


def test_an_ipopt_code_past_the_table_is_failed():
    assert classify("ipopt", len(_IPOPT_RETURNS)) == "failed"
