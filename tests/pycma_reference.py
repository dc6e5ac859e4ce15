"""Reference evaluation counts of CMA-ES from pycma (`pip install cma`), for tests/suite/search_cmaes.rs.

Runs pycma's CMA-ES with its defaults (active covariance update, default population, no
restarts) on Sphere, Rosenbrock and a rotated ellipsoid (condition 1e6) in 2, 5 and 10
dimensions from the start points and step sizes below, 25 seeds each, and counts the function
evaluations until the best value reaches the target 1e-10 (a run that stops before counts as a
failure). Then IPOP and BIPOP restarts on the 5-D Rastrigin function from uniform random
starts in [-5, 5]^5 (a new one at every restart, sigma0 = 2), target 1e-8, at most 2e5 evaluations. Writes
tests/data/pycma_reference.json; the Rust tests read it and never need Python.

    python3 tests/pycma_reference.py
"""

import json
import math
import pathlib

import cma
import numpy as np

TARGET = 1e-10
SEEDS = range(1, 26)


def sphere(x):
    return float(np.sum(np.asarray(x) ** 2))


def rosenbrock(x):
    x = np.asarray(x)
    return float(np.sum(100.0 * (x[1:] - x[:-1] ** 2) ** 2 + (1.0 - x[:-1]) ** 2))


def rotation(n, seed=12345):
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def ellipsoid(n):
    rot = rotation(n)
    scales = np.array([1e6 ** (i / (n - 1)) for i in range(n)]) if n > 1 else np.ones(1)

    def f(x):
        y = rot @ np.asarray(x)
        return float(np.sum(scales * y * y))

    return f


def rastrigin(x):
    x = np.asarray(x)
    return float(10.0 * len(x) + np.sum(x * x - 10.0 * np.cos(2.0 * math.pi * x)))


# (name, function of n, start point of n, sigma0)
PROBLEMS = [
    ("sphere", lambda n: sphere, lambda n: [1.0] * n, 1.0),
    ("rosenbrock", lambda n: rosenbrock, lambda n: [0.0] * n, 0.5),
    ("ellipsoid", ellipsoid, lambda n: [1.0] * n, 1.0),
]


def count(f, x0, sigma0, seed):
    es = cma.CMAEvolutionStrategy(
        x0, sigma0, {"seed": seed, "verbose": -9, "ftarget": TARGET, "maxfevals": 1e6}
    )
    while not es.stop():
        xs = es.ask()
        values = [f(x) for x in xs]
        es.tell(xs, values)
        if min(values) <= TARGET:
            return es.countevals, True
    return es.countevals, False


def main():
    out = {"target": TARGET, "pycma_version": cma.__version__, "runs": []}
    for name, make, start, sigma0 in PROBLEMS:
        for n in (2, 5, 10):
            f = make(n)
            counts = [count(f, start(n), sigma0, s) for s in SEEDS]
            ok = [c for c, success in counts if success]
            entry = {
                "function": name,
                "dimension": n,
                "start": start(n),
                "sigma0": sigma0,
                "seeds": len(counts),
                "successes": len(ok),
                "evaluations": [c for c, _ in counts],
                "success": [s for _, s in counts],
                "median_evaluations": float(np.median(ok)) if ok else None,
            }
            out["runs"].append(entry)
            print(name, n, entry["successes"], entry["median_evaluations"])
    restarts = []
    for bipop in (False, True):
        counts = []
        for seed in range(1, 16):
            starts = np.random.default_rng(seed)
            res = cma.fmin(
                rastrigin,
                lambda: starts.uniform(-5.0, 5.0, 5),
                2.0,
                {"seed": seed, "verbose": -9, "ftarget": 1e-8, "maxfevals": 2e5},
                restarts=9,
                incpopsize=2,
                bipop=bipop,
            )
            success = res[1] <= 1e-8
            counts.append((int(res[3]), bool(success)))
        ok = [c for c, s in counts if s]
        restarts.append(
            {
                "strategy": "bipop" if bipop else "ipop",
                "function": "rastrigin",
                "dimension": 5,
                "target": 1e-8,
                "max_evaluations": 2e5,
                "seeds": len(counts),
                "successes": len(ok),
                "evaluations": [c for c, _ in counts],
                "median_evaluations": float(np.median(ok)) if ok else None,
            }
        )
        print("rastrigin", bipop, len(ok), restarts[-1]["median_evaluations"])
    out["restarts"] = restarts
    path = pathlib.Path(__file__).parent / "data" / "pycma_reference.json"
    path.write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
