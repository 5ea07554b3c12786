#!/usr/bin/env python3
"""Times the public Python GPS reference (cbfinn/gps) on a reference case file, so that
`solver_bench` can compare against a timing taken on the same inputs, machine and run.

    python3 scripts/time_gps_reference.py --gps-src GPS/python CASE.json [--seconds S]

Prints one JSON line {"file", "kind", "reps", "median_s", "median_cpu_s", "max_abs_err"}:
median wall and process-CPU time of one call, and the largest deviation of the timed
call's outputs from the case's stored reference outputs (a check that this harness runs
the reference as the case generator did). Needs numpy and scipy, and the cbfinn/gps
source tree (commit 82fa6cc, the one the cases name), whose `python/` folder is
`--gps-src`. Two import shims stand in for modules the timed code never calls (as in the
case generator): `cPickle` is `pickle`, and `gps.proto.gps_pb2` is a stub.

Timed operations, as in `solver_bench`:
- `lqr_dgd`: `TrajOptLQRPython.update` (the full eta search, cost augmentation included);
- `dynamics_fit_gmm_prior`: `DynamicsLRPrior.fit` given the prior fitted by one
  `update_prior` on the same data (the EM is not timed).
"""
import os

# Single-threaded BLAS, as the Rust side is timed on one thread (and on a shared 2-core
# machine a threaded BLAS mostly waits); set before numpy loads its BLAS.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import pickle  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import types  # noqa: E402

import numpy as np  # noqa: E402


def install_shims():
    """`cPickle` -> `pickle`; `gps.proto.gps_pb2` -> a module whose every name is 0."""
    sys.modules.setdefault("cPickle", pickle)
    proto = types.ModuleType("gps.proto")
    pb2 = types.ModuleType("gps.proto.gps_pb2")
    pb2.__getattr__ = lambda name: 0
    proto.gps_pb2 = pb2
    sys.modules["gps.proto"] = proto
    sys.modules["gps.proto.gps_pb2"] = pb2


def time_repeatedly(op, seconds):
    """At least 20 calls and `seconds` of calls (at most 10 000): median wall and CPU s."""
    op()  # warm-up
    wall, cpu = [], []
    start = time.perf_counter()
    while len(wall) < 20 or (time.perf_counter() - start < seconds and len(wall) < 10_000):
        c0, t0 = time.process_time(), time.perf_counter()
        op()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return len(wall), statistics.median(wall), statistics.median(cpu)


def arr(v):
    return np.array(v, dtype=np.float64)


def lqr_dgd(case, seconds):
    from gps.algorithm.algorithm_traj_opt import AlgorithmTrajOpt
    from gps.algorithm.algorithm_utils import IterationData, TrajectoryInfo
    from gps.algorithm.policy.lin_gauss_policy import LinearGaussianPolicy
    from gps.algorithm.traj_opt.traj_opt_lqr_python import TrajOptLQRPython
    from gps.utility.general_utils import BundleType

    cfg, inp, out = case["config"], case["inputs"], case["outputs"]
    prev = LinearGaussianPolicy(
        arr(inp["prev_K"]),
        arr(inp["prev_k"]),
        arr(inp["prev_pol_covar"]),
        arr(inp["prev_chol_pol_covar"]),
        arr(inp["prev_inv_pol_covar"]),
    )
    info = TrajectoryInfo()
    info.dynamics = BundleType(
        {"Fm": arr(inp["Fm"]), "fv": arr(inp["fv"]), "dyn_covar": arr(inp["dyn_covar"])}
    )
    info.x0mu, info.x0sigma = arr(inp["x0mu"]), arr(inp["x0sigma"])
    info.Cm, info.cv = arr(inp["Cm"]), arr(inp["cv"])
    # An AlgorithmTrajOpt without its agent and samples: the eta search reads only these.
    alg = AlgorithmTrajOpt.__new__(AlgorithmTrajOpt)
    alg.T = cfg["T"]
    alg.base_kl_step = inp["base_kl_step"]
    alg._hyperparams = {"max_ent_traj": cfg["max_ent_traj"]}
    cur = IterationData()
    cur.traj_info, cur.traj_distr = info, prev
    cur.step_mult = inp["step_mult"]
    alg.cur = [cur]
    traj_opt = TrajOptLQRPython(cfg["traj_opt_hyperparams"])
    result = {}

    def op():
        cur.eta = inp["eta"]
        result["out"] = traj_opt.update(0, alg)

    reps, wall, cpu = time_repeatedly(op, seconds)
    distr, eta = result["out"]
    err = max(
        float(np.max(np.abs(distr.K - arr(out["K"])))),
        float(np.max(np.abs(distr.k - arr(out["k"])))),
        abs(eta - out["eta"]),
    )
    return reps, wall, cpu, err


def dynamics_fit(case, seconds):
    from gps.algorithm.dynamics.dynamics_lr_prior import DynamicsLRPrior
    from gps.algorithm.dynamics.dynamics_prior_gmm import DynamicsPriorGMM

    cfg, inp, out = case["config"], case["inputs"], case["outputs"]
    X, U = arr(inp["X"]), arr(inp["U"])
    prior = dict(cfg["prior_hyperparams"], type=DynamicsPriorGMM)
    dyn = DynamicsLRPrior(dict(cfg["dynamics_hyperparams"], prior=prior))
    np.random.seed(cfg["gmm_seed"])  # draws the EM's initial assignment, gmm_init_cidx
    dyn.prior.update(X, U)
    reps, wall, cpu = time_repeatedly(lambda: dyn.fit(X, U), seconds)
    err = max(
        float(np.max(np.abs(dyn.Fm - arr(out["Fm"])))),
        float(np.max(np.abs(dyn.fv - arr(out["fv"])))),
        float(np.max(np.abs(dyn.dyn_covar - arr(out["dyn_covar"])))),
    )
    return reps, wall, cpu, err


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--gps-src", required=True, help="cbfinn/gps's python/ folder")
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("case")
    args = parser.parse_args()
    sys.path.insert(0, args.gps_src)
    install_shims()
    with open(args.case) as f:
        case = json.load(f)
    kind = case["config"]["kind"]
    timed = {"lqr_dgd": lqr_dgd, "dynamics_fit_gmm_prior": dynamics_fit}.get(kind)
    if timed is None:
        sys.exit(f"{args.case}: kind {kind!r} is not timed")
    reps, wall, cpu, err = timed(case, args.seconds)
    print(json.dumps({
        "file": args.case, "kind": kind, "reps": reps, "median_s": wall,
        "median_cpu_s": cpu, "max_abs_err": err,
    }))


if __name__ == "__main__":
    main()
