"""Reference sensitivity indices from SALib 1.6 (`pip install SALib`), for tests/suite/search_sensitivity.rs.

Ishigami function (a = 7, b = 0.1) on [-pi, pi]^3:
- Sobol: SALib's Saltelli/Sobol design (`SALib.sample.sobol.sample`, N = 1024, no second-order
  indices), the model outputs Y, and `SALib.analyze.sobol.analyze` (1000 resamples, 95 %).
- Morris: `SALib.sample.morris.sample` (50 trajectories, 4 levels), the inputs X and outputs Y,
  and `SALib.analyze.morris.analyze` (1000 resamples, 95 %).
Writes tests/data/salib_reference.json; the Rust tests read it and never need Python.

    python3 tests/salib_reference.py
"""

import importlib.metadata
import json
import math
import pathlib

import numpy as np
from SALib.analyze import morris as morris_analyze
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample

PROBLEM = {
    "num_vars": 3,
    "names": ["x1", "x2", "x3"],
    "bounds": [[-math.pi, math.pi]] * 3,
}


def ishigami(x, a=7.0, b=0.1):
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def main():
    x = sobol_sample.sample(PROBLEM, 1024, calc_second_order=False, seed=7)
    y = ishigami(x)
    si = sobol_analyze.analyze(
        PROBLEM, y, calc_second_order=False, num_resamples=1000, conf_level=0.95, seed=11
    )
    xm = morris_sample.sample(PROBLEM, 50, num_levels=4, seed=5)
    ym = ishigami(xm)
    mi = morris_analyze.analyze(
        PROBLEM, xm, ym, num_resamples=1000, conf_level=0.95, num_levels=4, seed=13
    )
    out = {
        "salib_version": importlib.metadata.version("SALib"),
        "sobol": {
            "base_samples": 1024,
            "factors": 3,
            "y": y.tolist(),
            "S1": si["S1"].tolist(),
            "S1_conf": si["S1_conf"].tolist(),
            "ST": si["ST"].tolist(),
            "ST_conf": si["ST_conf"].tolist(),
        },
        "morris": {
            "trajectories": 50,
            "levels": 4,
            "x": xm.tolist(),
            "y": ym.tolist(),
            "mu": np.asarray(mi["mu"]).tolist(),
            "mu_star": np.asarray(mi["mu_star"]).tolist(),
            "sigma": np.asarray(mi["sigma"]).tolist(),
            "mu_star_conf": np.asarray(mi["mu_star_conf"]).tolist(),
        },
    }
    path = pathlib.Path(__file__).parent / "data" / "salib_reference.json"
    path.write_text(json.dumps(out) + "\n")
    print("S1", si["S1"], "ST", si["ST"])
    print("mu*", mi["mu_star"])


if __name__ == "__main__":
    main()
