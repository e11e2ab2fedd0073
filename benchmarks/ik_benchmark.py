"""IK benchmark: the closed form (scalar and vectorized) against an iterative solver, in one run.

Prints microseconds per target and the worst position error for each solver on the same reachable targets,
and the ratios between them. Targets come from random joint vectors inside the limits (so every one is
reachable), pushed through forward kinematics. ikpy (a development dependency) is the iterative reference;
it is far slower, so it solves a subset (``--iterative N``) and its figures are per target.

    .venv/bin/python benchmarks/ik_benchmark.py [--targets 100000] [--iterative 300]

Goals (issue 2): vectorized >= 1,000,000 targets/s on the 2-core machine, and >= 100x faster than the
iterative solver per target at equal or better accuracy.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np

from console.arm import kinematics as k
from console.arm import safety
from console.arm.model import ArmModel


def reachable_targets(model: ArmModel, n: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lo, hi = np.array(model.min_deg), np.array(model.max_deg)
    rows = []
    while sum(len(r) for r in rows) < n:
        q = rng.uniform(lo, hi, size=(2 * n, 6))
        keep = safety.check_joints_batch(model, q) & (np.abs(np.cos(np.radians(q[:, 2]))) < k.SINGULARITY_LIMIT)
        rows.append(q[keep])
    q = np.concatenate(rows)[:n]
    tips = k.forward_batch(model, q)
    return tips[:, :3].copy(), tips[:, 3].copy()


def position_errors(model: ArmModel, q: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    return np.linalg.norm(k.forward_batch(model, q)[:, :3] - xyz, axis=1)


def time_scalar(model: ArmModel, xyz: np.ndarray, pitch: np.ndarray, count: int) -> tuple[float, float]:
    solutions = np.empty((count, 5))
    start = time.perf_counter()
    for i in range(count):
        solutions[i] = k.inverse(model, xyz[i, 0], xyz[i, 1], xyz[i, 2], pitch[i])
    elapsed = time.perf_counter() - start
    return elapsed / count * 1e6, float(position_errors(model, solutions, xyz[:count]).max())


def time_vectorized(model: ArmModel, xyz: np.ndarray, pitch: np.ndarray, repeats: int = 5) -> tuple[float, float]:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        q, ok, _ = k.inverse_batch(model, xyz, pitch)
        best = min(best, time.perf_counter() - start)
    assert ok.all(), "every benchmark target is reachable by construction"
    return best / len(xyz) * 1e6, float(position_errors(model, q, xyz).max())


def ikpy_chain(model: ArmModel):
    from ikpy.chain import Chain
    from ikpy.link import OriginLink, URDFLink

    def bounds(name: str) -> tuple[float, float]:
        j = model.joint(name)
        return (math.radians(j.min_deg), math.radians(j.max_deg))

    pitch_axis = [0, -1, 0]  # links lie along +x; rotating about -y lifts them (counter-clockwise positive)
    links = [
        OriginLink(),
        URDFLink("base", [0, 0, 0], [0, 0, 0], rotation=[0, 0, 1], bounds=bounds("base")),
        URDFLink("shoulder", [0, 0, model.d1], [0, 0, 0], rotation=pitch_axis, bounds=bounds("shoulder")),
        URDFLink("elbow", [model.l1, 0, 0], [0, 0, 0], rotation=pitch_axis, bounds=bounds("elbow")),
        URDFLink("wrist", [model.l2, 0, 0], [0, 0, 0], rotation=pitch_axis, bounds=bounds("wrist")),
        URDFLink("tip", [model.l3, 0, 0], [0, 0, 0], joint_type="fixed"),
    ]
    return Chain(links, active_links_mask=[False, True, True, True, True, False])


def time_ikpy(model: ArmModel, xyz: np.ndarray, pitch: np.ndarray, count: int) -> tuple[float, float]:
    chain = ikpy_chain(model)
    initial = [0.0, 0.0, math.radians(90), math.radians(-90), 0.0, 0.0]  # the home pose: a fair cold start
    solutions = np.zeros((count, 5))
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(count):
            psi, t1 = math.radians(pitch[i]), math.atan2(xyz[i, 1], xyz[i, 0])
            direction = [math.cos(psi) * math.cos(t1), math.cos(psi) * math.sin(t1), math.sin(psi)]
            angles = chain.inverse_kinematics(xyz[i], target_orientation=direction, orientation_mode="X",
                                              initial_position=initial)
            solutions[i, :4] = np.degrees(angles[1:5])
    elapsed = time.perf_counter() - start
    errors = position_errors(model, solutions, xyz[:count])
    misses = int((errors > 1.0).sum())
    print(f"ikpy: median error {np.median(errors):.2e} mm, {misses}/{count} targets missed by more than 1 mm")
    return elapsed / count * 1e6, float(errors.max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--targets", type=int, default=100_000)
    parser.add_argument("--scalar", type=int, default=20_000, help="targets for the scalar solver")
    parser.add_argument("--iterative", type=int, default=300, help="targets for ikpy")
    args = parser.parse_args()

    model = ArmModel.lynx6()
    xyz, pitch = reachable_targets(model, args.targets)
    scalar_us, scalar_err = time_scalar(model, xyz, pitch, min(args.scalar, args.targets))
    vector_us, vector_err = time_vectorized(model, xyz, pitch)
    try:
        ikpy_us, ikpy_err = time_ikpy(model, xyz, pitch, min(args.iterative, args.targets))
    except ImportError:
        ikpy_us = ikpy_err = math.nan
        print("ikpy is not installed: pip install -e '.[dev]' for the iterative reference")

    print(f"targets: {args.targets} reachable (random joint vectors inside the limits, through FK)")
    print(f"{'solver':<26}{'us/target':>12}{'targets/s':>14}{'max error mm':>15}")
    for name, us, err in (("closed form, scalar", scalar_us, scalar_err),
                          ("closed form, vectorized", vector_us, vector_err),
                          ("ikpy (iterative)", ikpy_us, ikpy_err)):
        print(f"{name:<26}{us:>12.3f}{1e6 / us:>14,.0f}{err:>15.2e}")
    print(f"ratio ikpy / vectorized: {ikpy_us / vector_us:,.0f}x per target")
    print(f"ratio ikpy / scalar:     {ikpy_us / scalar_us:,.0f}x per target")
    print(f"ratio scalar / vectorized: {scalar_us / vector_us:,.1f}x")
    goal = "met" if 1e6 / vector_us >= 1e6 else "NOT met"
    print(f"goal >= 1,000,000 targets/s vectorized: {goal}")


if __name__ == "__main__":
    main()
