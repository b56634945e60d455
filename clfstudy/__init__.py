"""clfstudy: batch studies of a canonical-Lyapunov-function tracking controller.

A study runs every case twice, on the simplified model (1)-(3) and on the full
model (1)-(2), under the same control laws (10) and (12), and measures whether
the simplified model is adequate.
"""
from .version import __version__

__all__ = ["__version__", "simulate"]


def simulate(case=None, model="full", **options):
    """Simulate one closed loop; see :func:`clfstudy.engine.simulate`."""
    from .engine import simulate as _simulate

    return _simulate(case, model, **options)
