"""How imuedge starts Python for one of its own modules (the simulated node, the runtime, the MCAP writer).

``python -m`` puts the working directory first on ``sys.path``; run from a checkout, its ``imuedge/`` folder (the
application alone, without the stages the install maps under it) would shadow the installed package. ``-P``
(Python ≥ 3.11) leaves the working directory out, so the child imports what the parent imported.
"""

from __future__ import annotations

import sys


def python_module(module: str) -> list[str]:
    """argv that runs ``module`` with this interpreter, the installed imuedge first."""
    return [sys.executable, *(["-P"] if sys.version_info >= (3, 11) else []), "-m", module]
