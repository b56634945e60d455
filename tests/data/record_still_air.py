"""Re-record tests/data/still_air_before.json: the trajectory hashes of the still-air runs.

Run deliberately, when a change of the engine is meant to change the stored bits
(``PYTHONPATH=. python tests/data/record_still_air.py``); the test that reads the file
(tests/test_uncertainty.py) then pins every later change to these bits.
"""
import hashlib
import json
import platform
import sys
from pathlib import Path

import numba
import numpy as np

from clfstudy import simulate
from clfstudy.trajectory import TRAJECTORY_COLUMNS

HERE = Path(__file__).parent
WIND_COLUMNS = ("u_g", "w_g", "alpha_a", "v_a")


def main() -> None:
    path = HERE / "still_air_before.json"
    old = json.loads(path.read_text())
    columns = [c for c in TRAJECTORY_COLUMNS if c not in WIND_COLUMNS]
    runs = {}
    for key in old["runs"]:
        name, model = key.split("/")
        run = simulate(old["cases"][name], model)
        digest = hashlib.sha256()
        for c in columns:
            digest.update(np.ascontiguousarray(run[c]).tobytes())
        runs[key] = {"sha256": digest.hexdigest(), "n_rhs": run.n_rhs, "n_steps": run.n_steps,
                     "status": run.status, "max_abs_e_theta": float(np.abs(run["e_theta"]).max())}
    record = {"platform": [platform.machine(), sys.platform], "numpy": np.__version__,
              "numba": numba.__version__, "runs": runs, "cases": old["cases"]}
    path.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
