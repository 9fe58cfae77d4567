"""A fault-injecting agent for the Ray backend's tests: it kills its worker process.

:class:`FaultAgent` drives like :class:`~socialrow.agents.rule_based.IDMAgent`, except that
where the environment variable :data:`FAULT_DIR_ENV` names a folder, the first time it is reset
for an episode (its reset seed) it leaves a marker file there and ends its process with
``os._exit(1)``, as a crashed or killed worker would. The next attempt finds the marker and
drives the episode normally, so an episode dies once and is then finished. Without the variable
(the test's own process, a clean run) it is the plain IDM agent.

Ray's workers import it as ``ray_fault_agent:FaultAgent``: the test puts this folder on their
``PYTHONPATH``.
"""

from __future__ import annotations

import os
from pathlib import Path

from socialrow.agents.rule_based import IDMAgent

FAULT_DIR_ENV = "SOCIALROW_TEST_FAULT_DIR"
"""Folder of the markers; unset, the agent never kills anything."""


class FaultAgent(IDMAgent):
    """IDM that kills its process the first time it is reset for an episode."""

    def reset(self, seed: int | None = None) -> None:
        """Die once per reset seed (see the module docstring), else reset as IDM."""
        folder = os.environ.get(FAULT_DIR_ENV)
        if folder:
            marker = Path(folder) / f"died-{seed}"
            if not marker.exists():
                marker.write_text("killed its worker once\n")
                os._exit(1)
        super().reset(seed)
