"""clfstudy: batch studies of a canonical-Lyapunov-function tracking controller.

A study runs every case twice, on the simplified model (1)-(3) and on the full
model (1)-(2), under the same control laws (10) and (12), and measures whether
the simplified model is adequate.

``clfstudy.simulate(case, model)`` runs one closed loop; ``clfstudy.load(DIR)``
opens stored results (``.runs``, ``.pairs``, ``.trajectories(...)``).
"""
from .version import __version__

__all__ = ["__version__", "simulate", "load"]


def simulate(case=None, model="full", **options):
    """Simulate one closed loop; see :func:`clfstudy.engine.simulate`."""
    from .engine import simulate as _simulate

    return _simulate(case, model, **options)


def load(path):
    """Open a results directory; see :func:`clfstudy.store.load`."""
    from .store import load as _load

    return _load(path)
