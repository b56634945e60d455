"""Versions: the package version and a hash of the simulation code.

The code hash enters every case id, so results computed by a different version
of the equations or the integrator are never mixed with new ones on resume.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

__version__ = "0.1.0"

# The modules whose source defines what a run computes.
SIMULATION_MODULES = ("aircraft.py", "model.py", "control.py", "engine.py", "canonical.py", "pipeline.py",
                      "adequacy/__init__.py", "adequacy/common.py", "adequacy/bounded.py",
                      "adequacy/topology.py")


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (first 16 hex digits) of the simulation modules' source text."""
    digest = hashlib.sha256()
    here = Path(__file__).parent
    for name in SIMULATION_MODULES:
        path = here / name
        digest.update(name.encode())
        if path.exists():
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]
