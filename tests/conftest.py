"""The suite's environment: kernels compiled where a test first calls them, as before a first run
could read them as Python.

In a new clone numba's cache is empty: a library run would then read the kernels as Python and
warn (``CompileWarning``, an error under the suite's ``filterwarnings``), and many batched runs
would take minutes so. ``NSBCONTROL_COMPILE=wait`` makes every run, in this process and in the
``nsb`` processes the tests start, compile instead; ``tests/test_compiling.py`` takes it away
where it plays a first run.
"""

from __future__ import annotations

import os

from nsbcontrol.sim.compiling import ENV

os.environ.setdefault(ENV, "wait")
