"""The forkserver preload of the loky backend: one thread per process, then every kernel loaded.

Importing this module is its job (:func:`multiprocessing.set_forkserver_preload` imports
it in the fork server): the server limits its thread pools to one thread
(:data:`clfstudy.run.executors.THREAD_ENV`, before numba or a BLAS library starts one) and loads
the kernels of :func:`clfstudy.run.pipeline.run_case` from numba's cache, so that every worker
forked from it starts with them loaded.  Nothing else imports it.
"""
from __future__ import annotations

import os

from .executors import THREAD_ENV

os.environ.update(THREAD_ENV)

from .pipeline import warm_up  # noqa: E402 - after the thread limits

try:
    warm_up()
except Exception:  # noqa: BLE001 - an optimisation: a worker loads what it needs on its own
    pass
