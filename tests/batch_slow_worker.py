"""A ``dask worker --preload`` module for tests/test_batch.py: every case takes at least
``SPECTRASHADE_TEST_TASK_DELAY`` seconds longer, so that a test can kill a worker or
interrupt a study while cases are in flight. The results are the engine's, unchanged.

Not a test module (pytest collects ``test_*.py`` only)."""

import os
import time

import engine.tools.batch as batch

_DELAY = float(os.environ.get("SPECTRASHADE_TEST_TASK_DELAY", "0"))
# dask imports a preload module more than once: wrap the engine's function, never a wrapper
_ORIGINAL = batch.__dict__.setdefault("_unslowed_run_case", batch.run_case)


def slow_run_case(scene, task):
    time.sleep(_DELAY)
    return _ORIGINAL(scene, task)


# Tasks name the function as engine.tools.batch.run_case; a worker that imported this module
# finds the slow one under that name.
batch.run_case = slow_run_case
