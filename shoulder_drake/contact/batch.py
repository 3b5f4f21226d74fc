"""Many fixed-rotation equilibria at once: warm starts from the nearest solved force, two chains in parallel.

With the humerus held at one orientation (``R_JH``, the study's I), an
equilibrium depends on the applied force alone.  So the forces are solved
in a fixed order, each from the converged solution (translation and
Broyden Jacobian) whose force is nearest, and a force solved before (the
same bits) is not solved again.  The order is cut into ``chains``
contiguous chains, each with its own warm starts, so the chains are
independent: they run on worker processes when ``processes`` > 1 and give
the same numbers in one process or several.  Two chains cost the second
chain's first start (one cold start more) and halve the wall time on two
cores.
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from .._checks import finite_array, positive_int
from .._pool import map_jobs
from .equilibrium import SEATED, Equilibrium, solve_equilibrium

#: Chains the forces are cut into (whatever the number of processes, so results do not depend on it).
CHAINS = 2
#: Convergence of these equilibria: unbalanced force <= RTOL x the load (solve_equilibrium's default is 1e-3).
#: Tighter, so the translation does not depend on where the solve started: at 1e-3 the soft anterior
#: direction left 0.01 mm between warm starts; one more Newton step brings that under 1 micrometre.
RTOL = 1e-4


def _solve_chain(state, job) -> list[tuple[Equilibrium, float]]:
    cp, R_JH = state
    solved: dict[bytes, Equilibrium] = {}
    # (force, translation, Jacobian, contact force there: the start's residual, one evaluation fewer)
    seats: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    out = []
    for F in job:
        t0 = time.perf_counter()
        eq = solved.get(F.tobytes())
        if eq is None:
            near = min(seats, key=lambda c: float(np.linalg.norm(c[0] - F)), default=(None,) * 4)
            eq = solve_equilibrium(cp, R_JH, F, p0=near[1], J0=near[2], rtol=RTOL, contact0_J_N=near[3])
            solved[F.tobytes()] = eq
            if eq.status == SEATED:
                seats.append((F.copy(), eq.translation_J_m, eq.jacobian, eq.contact_force_J_N))
        out.append((eq, time.perf_counter() - t0))
    return out


def solve_equilibria(cp, R_JH: np.ndarray, forces_J_N: Sequence[np.ndarray], *, processes: int = 1,
                     chains: int = CHAINS) -> list[tuple[Equilibrium, float]]:
    """Equilibria of the head under each applied force (module docstring).

    Parameters
    ----------
    cp : ContactPlant
    R_JH : (3, 3) humerus orientation, the same for every force
    forces_J_N : sequence of (3,) N, applied forces on the humerus in J, in the order to solve them
        (neighbours in the sequence should be similar: they share warm starts)
    processes : worker processes for the chains (1: all here)
    chains : contiguous chains the sequence is cut into

    Returns
    -------
    list of (Equilibrium, seconds spent on it), in the order of ``forces_J_N``
    """
    R_JH = finite_array("R_JH", R_JH, (3, 3))
    F = [finite_array(f"forces_J_N[{i}]", f, (3,)) for i, f in enumerate(forces_J_N)]
    n = min(positive_int("chains", chains), max(len(F), 1))
    cuts = np.linspace(0, len(F), n + 1).round().astype(int)
    jobs = [F[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
    done = map_jobs(_solve_chain, jobs, state=(cp, R_JH), processes=positive_int("processes", processes))
    return [r for chain in done for r in chain]


__all__ = ["solve_equilibria", "CHAINS"]
