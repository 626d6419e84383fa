"""The planner's warm start in a forked process, for `stlmission plan`.

A command pays for its imports (pandas, SciPy's filters, CasADi's NLP modules, Pinocchio's
model). The point-mass MILP (`compiler.planning.milp`) needs only highspy, so
`stlmission plan` forks it off as soon as the mission is read (reading it imports neither
SciPy's optimiser and filters nor pandas) and loads the rest meanwhile, on the other core;
the planner then starts from the MILP's `Guess` as if it had computed it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from stlmission.mission import Mission

import multiprocessing
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection

from stlmission.compiler.planning.options import PlannerOptions

# [s] an answer later than this means a stuck child: the planner computes the warm start
# (far beyond the MILP's default time limit and its imports)
ANSWER_TIMEOUT = 60.0


def start_warm_start(mission: Mission, options: PlannerOptions | None = None
                     ) -> Callable[[], object | None]:
    """Start a multirotor mission's MILP warm start
    (`compiler.planning.milp.multirotor_warm_start`, with ``options``, default: the plan
    block's) in a forked process. The returned function waits for its
    `compiler.planning.choices.Guess`; it gives None when the vehicle is not a multirotor,
    the process cannot fork safely, or the child failed, and the planner then computes the
    warm start itself (and reports any error there, in the usual way).

    Forks only a single-threaded process: a fork copies no other thread, and a lock one
    of them held (an import's, a logger's) would never be released in the child.
    """
    if (mission.vehicle_path is None or mission.ir.start is None
            or mission.ir.vehicle_kind != "multirotor"
            or "fork" not in multiprocessing.get_all_start_methods()
            or threading.active_count() > 1):
        return lambda: None
    context = multiprocessing.get_context("fork")
    receiver, sender = context.Pipe(duplex=False)
    # daemon: an interrupted command does not wait for the MILP
    process = context.Process(target=_solve, args=(mission, options, sender), daemon=True)
    process.start()
    sender.close()

    def wait() -> object | None:
        guess = None
        try:
            if receiver.poll(ANSWER_TIMEOUT):
                guess = receiver.recv()
        except EOFError:  # the process died without an answer
            pass
        process.join(timeout=5.0)
        if process.is_alive():
            process.terminate()
            process.join()
        receiver.close()
        return guess

    return wait


def _solve(mission: Mission, options: PlannerOptions | None, sender: Connection) -> None:
    try:
        from stlmission.compiler.planning.milp import multirotor_warm_start

        sender.send(multirotor_warm_start(mission.compiled, options))
    except Exception:  # the planner recomputes it and reports the error itself
        sender.send(None)
    finally:
        sender.close()
