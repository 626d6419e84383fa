"""Stand-in stages whose worker process dies, for the executor fault tests
(``[sweep] stages = ".../support/crashing_stages.py:CrashingStages"``).

`CrashingStages` is `StandInStages` (``tests/support/sweep_standins.py``) whose planner,
driven by the ``[plan]`` options, can kill the process it runs in:

* ``die_at`` (a weight): the cell whose ``energy_weight`` equals it dies, before the
  stand-in's ``sleep``, as a segfault in a native solver or the out-of-memory killer
  would take it down;
* ``die_how``: ``"exit"`` (``os._exit(3)``, the default) or ``"kill"`` (SIGKILL);
* ``die_log`` (a folder): every attempt of the dying cell leaves a file there first;
* ``die_once = true``: it dies only on its first attempt (a worker lost to something
  else than its cell);
* ``started`` (a folder): every cell leaves a file there when its planner starts, so a
  test can wait for a cell to be running.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stlmission.mission import Mission
from tests.support.sweep_standins import StandInStages

__all__ = ["CrashingStages", "DIED_EXIT_CODE"]

DIED_EXIT_CODE = 3


class CrashingStages(StandInStages):
    """`StandInStages` with a planner that can kill its worker process (module docstring)."""

    def solve(self, mission: Mission, options: Mapping[str, Any]) -> Any:
        weight = float(options.get("energy_weight", 0.5))
        if options.get("started"):
            started = Path(options["started"])
            started.mkdir(parents=True, exist_ok=True)
            (started / f"{weight}-{os.getpid()}").touch()
        if "die_at" in options and weight == float(options["die_at"]):
            log = Path(options["die_log"])
            log.mkdir(parents=True, exist_ok=True)
            first = not any(log.iterdir())
            (log / f"attempt-{os.getpid()}").touch()
            if first or not options.get("die_once"):
                if options.get("die_how", "exit") == "kill":
                    os.kill(os.getpid(), signal.SIGKILL)
                os._exit(DIED_EXIT_CODE)
        return super().solve(mission, options)
