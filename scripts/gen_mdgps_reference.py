#!/usr/bin/env python3
"""Generates the MDGPS reference cases of lfd-core's reference test from the public Python GPS
code (cbfinn/gps), so that the C-step's cost terms, its eta search against the policy's
linearisation and the step-size rule are checked against `AlgorithmMDGPS` itself:

    python3 scripts/gen_mdgps_reference.py --gps-src GPS/python \
        [--out crates/lfd-core/tests/reference/mdgps]

Needs numpy and scipy only, and the cbfinn/gps source tree (commit 82fa6cc, the one the
other reference cases name), whose `python/` folder is `--gps-src`. Two import shims stand
in for modules the called code never uses (as for the other cases): `cPickle` is `pickle`,
and `gps.proto.gps_pb2` is a stub. The reference objects are built with `__new__` and only
the attributes the called methods read, so no agent, sample or policy network is needed.

Cases (the layout of ../shared/reference/gps/README.md: `source`, `config` with `kind`,
`inputs`, `outputs`; arrays nested row-major, y = [x; u], `chol_*` upper factors):

- `mdgps_compute_costs_small.json`: `AlgorithmMDGPS.compute_costs` (cost plus eta times the
  KL terms to the policy linearisation, over eta + max_ent_traj), twice (`max_ent_traj` 0
  and 0.3; outputs `fCm`, `fcv` and `fCm_me`, `fcv_me`).
- `mdgps_dgd_small.json`: `TrajOptLQRPython.update` with an `AlgorithmMDGPS`, whose KL anchor
  is `pol_info.traj_distr()`, the policy linearisation, not the previous controller.
- `mdgps_stepadjust_small.json`, `mdgps_stepadjust_mc_small.json`: `AlgorithmMDGPS.
  _stepadjust` over M = 2 conditions with `step_rule` `laplace` and `mc`; outputs every
  condition's new `step_mult` and, observed by the harness (h), the estimates it compares
  (`TrajOptLQRPython.estimate_cost` of the same objects, summed over t).

Inputs come from `numpy.random.Generator(PCG64(SeedSequence([BASE_SEED, case_id, 0])))`.
Sizes: T=5, dX=4, dU=2.
"""
import argparse
import json
import os
import pickle
import sys
import types

import numpy as np

BASE_SEED = 20261222
T, DX, DU = 5, 4, 2
D = DX + DU
COMMIT = "82fa6cc930c4392d55d2525f6b792089f1d2ccfe"


def install_shims():
    """`cPickle` -> `pickle`; `gps.proto.gps_pb2` -> a module whose every name is 0."""
    sys.modules.setdefault("cPickle", pickle)
    proto = types.ModuleType("gps.proto")
    pb2 = types.ModuleType("gps.proto.gps_pb2")
    pb2.__getattr__ = lambda name: 0
    proto.gps_pb2 = pb2
    sys.modules["gps.proto"] = proto
    sys.modules["gps.proto.gps_pb2"] = pb2


def rng(case_id):
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([BASE_SEED, case_id, 0])))


def spd(g, n, scale=1.0, floor=0.2):
    a = g.standard_normal((n, n))
    return scale * (a @ a.T / n + floor * np.eye(n))


def upper_chol(a):
    import scipy.linalg
    return scipy.linalg.cholesky(a)


def controller(g, gain=0.3, var=0.5):
    """K [T,dU,dX], k [T,dU], covariance, its upper Cholesky factor and inverse."""
    K = gain * g.standard_normal((T, DU, DX))
    k = g.standard_normal((T, DU))
    S = np.stack([spd(g, DU, var) for _ in range(T)])
    chol = np.stack([upper_chol(s) for s in S])
    inv = np.stack([np.linalg.inv(s) for s in S])
    return K, k, S, chol, inv


def dynamics(g):
    """Fm [T,dX,D] with a state block of spectral norm 0.9, fv, dyn_covar."""
    Fm = np.zeros((T, DX, D))
    for t in range(T):
        a = g.standard_normal((DX, DX))
        Fm[t, :, :DX] = 0.9 * a / np.linalg.norm(a, 2)
        Fm[t, :, DX:] = 0.5 * g.standard_normal((DX, DU))
    fv = 0.1 * g.standard_normal((T, DX))
    dyn_covar = np.stack([spd(g, DX, 0.01) for _ in range(T)])
    return Fm, fv, dyn_covar


def quadratic_cost(g):
    Cm = np.stack([spd(g, D, 1.0) for _ in range(T)])
    cv = g.standard_normal((T, D))
    cc = g.standard_normal(T)
    return Cm, cv, cc


def lists(d):
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}


def versions():
    import scipy
    return {"python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__}


def policy_info(K, k, S, chol):
    from gps.algorithm.algorithm_utils import PolicyInfo
    info = PolicyInfo({"T": T, "dU": DU, "dX": DX, "init_pol_wt": 0.01})
    info.pol_K, info.pol_k, info.pol_S, info.chol_pol_S = K, k, S, chol
    return info


def traj_info(Fm, fv, dyn_covar, x0mu, x0sigma, Cm, cv, cc):
    from gps.algorithm.algorithm_utils import TrajectoryInfo
    from gps.utility.general_utils import BundleType
    info = TrajectoryInfo()
    info.dynamics = BundleType({"Fm": Fm, "fv": fv, "dyn_covar": dyn_covar})
    info.x0mu, info.x0sigma = x0mu, x0sigma
    info.Cm, info.cv, info.cc = Cm, cv, cc
    return info


def mdgps(hyperparams):
    from gps.algorithm.algorithm_mdgps import AlgorithmMDGPS
    alg = AlgorithmMDGPS.__new__(AlgorithmMDGPS)
    alg._hyperparams = hyperparams
    alg.T, alg.dX, alg.dU = T, DX, DU
    return alg


def case_compute_costs():
    from gps.algorithm.algorithm_utils import IterationData
    g = rng(1)
    Cm, cv, _ = quadratic_cost(g)
    pol_K, pol_k, pol_S, chol_S, _ = controller(g)
    eta = 0.37
    out = {}
    for me, suffix in [(0.0, ""), (0.3, "_me")]:
        alg = mdgps({"max_ent_traj": me})
        cur = IterationData()
        cur.traj_info = traj_info(None, None, None, None, None, Cm, cv, None)
        cur.traj_distr = types.SimpleNamespace(T=T, dU=DU, dX=DX)
        cur.pol_info = policy_info(pol_K, pol_k, pol_S, chol_S)
        alg.cur = [cur]
        fCm, fcv = alg.compute_costs(0, eta)
        out["fCm" + suffix], out["fcv" + suffix] = fCm, fcv
    return {
        "source": f"cbfinn/gps {COMMIT}, python/gps/algorithm/algorithm_mdgps.py:AlgorithmMDGPS.compute_costs",
        "config": {"kind": "mdgps_compute_costs", "T": T, "dX": DX, "dU": DU,
                   "input_seed": [BASE_SEED, 1, 0], "max_ent_traj_cases": [0.0, 0.3],
                   "versions": versions()},
        "inputs": lists({"eta": eta, "Cm": Cm, "cv": cv, "pol_K": pol_K, "pol_k": pol_k,
                         "pol_S": pol_S, "chol_pol_S": chol_S}),
        "outputs": lists(out),
    }


def case_dgd():
    from gps.algorithm.algorithm_utils import IterationData
    from gps.algorithm.policy.lin_gauss_policy import LinearGaussianPolicy
    from gps.algorithm.traj_opt.traj_opt_lqr_python import TrajOptLQRPython
    from gps.algorithm.traj_opt.traj_opt_utils import traj_distr_kl
    g = rng(2)
    Fm, fv, dyn_covar = dynamics(g)
    Cm, cv, cc = quadratic_cost(g)
    x0mu, x0sigma = g.standard_normal(DX), spd(g, DX, 0.05)
    pol_K, pol_k, pol_S, chol_S, _ = controller(g)
    # The controller that drew the samples: not the anchor in MDGPS, but read for its sizes.
    K, k, S, chol, inv = controller(g)
    hyper = {"max_ent_traj": 0.0}
    alg = mdgps(hyper)
    alg.base_kl_step = 0.2
    cur = IterationData()
    cur.traj_info = traj_info(Fm, fv, dyn_covar, x0mu, x0sigma, Cm, cv, cc)
    cur.traj_distr = LinearGaussianPolicy(K, k, S, chol, inv)
    cur.pol_info = policy_info(pol_K, pol_k, pol_S, chol_S)
    cur.step_mult, cur.eta = 1.0, 1.0
    alg.cur = [cur]
    traj_opt = TrajOptLQRPython({})
    new, eta = traj_opt.update(0, alg)
    mu, sigma = traj_opt.forward(new, cur.traj_info)
    anchor = cur.pol_info.traj_distr()
    kl_per_step = traj_distr_kl(mu, sigma, new, anchor, tot=False)
    kl = traj_distr_kl(mu, sigma, new, anchor, tot=True)
    kl_step = 0.2 * 1.0 * T
    return {
        "source": f"cbfinn/gps {COMMIT}, python/gps/algorithm/traj_opt/traj_opt_lqr_python.py:TrajOptLQRPython.update (AlgorithmMDGPS)",
        "config": {"kind": "mdgps_dgd", "T": T, "dX": DX, "dU": DU,
                   "input_seed": [BASE_SEED, 2, 0], "max_ent_traj": 0.0,
                   "traj_opt_hyperparams": {}, "versions": versions(),
                   "also_uses": ["AlgorithmMDGPS.compute_costs", "PolicyInfo.traj_distr",
                                 "traj_distr_kl"]},
        "inputs": lists({"eta": 1.0, "base_kl_step": 0.2, "step_mult": 1.0, "Fm": Fm, "fv": fv,
                         "dyn_covar": dyn_covar, "x0mu": x0mu, "x0sigma": x0sigma, "Cm": Cm,
                         "cv": cv, "pol_K": pol_K, "pol_k": pol_k, "pol_S": pol_S,
                         "chol_pol_S": chol_S}),
        "outputs": lists({"K": new.K, "k": new.k, "pol_covar": new.pol_covar,
                          "chol_pol_covar": new.chol_pol_covar,
                          "inv_pol_covar": new.inv_pol_covar, "eta": eta, "kl_step": kl_step,
                          "traj_distr_kl": float(kl), "traj_distr_kl_per_step": kl_per_step,
                          "converged": bool(abs(kl - kl_step) < 0.1 * kl_step)}),
    }


def condition_inputs(g, shift):
    """One condition's previous and current model, linearisations, controller and costs."""
    d = {}
    for when in ("prev", "cur"):
        Fm, fv, dyn_covar = dynamics(g)
        Cm, cv, cc = quadratic_cost(g)
        d.update({f"{when}_Fm": Fm, f"{when}_fv": fv, f"{when}_dyn_covar": dyn_covar,
                  f"{when}_x0mu": 0.3 * g.standard_normal(DX),
                  f"{when}_x0sigma": spd(g, DX, 0.05),
                  f"{when}_Cm": Cm, f"{when}_cv": cv, f"{when}_cc": cc + shift,
                  f"{when}_cs": g.standard_normal((5, T)) + 3.0})
        pol_K, pol_k, pol_S, chol_S, _ = controller(g)
        d.update({f"{when}_pol_K": pol_K, f"{when}_pol_k": pol_k, f"{when}_pol_S": pol_S,
                  f"{when}_chol_pol_S": chol_S})
    K, k, S, chol, inv = controller(g)
    d.update({"new_K": K, "new_k": k, "new_pol_covar": S, "new_chol_pol_covar": chol,
              "new_inv_pol_covar": inv})
    return d


def stepadjust(conds, step_mults, rule):
    """Runs `_stepadjust` on the conditions; returns the new multipliers and the estimates."""
    from gps.algorithm.algorithm_utils import IterationData
    from gps.algorithm.policy.lin_gauss_policy import LinearGaussianPolicy
    from gps.algorithm.traj_opt.traj_opt_lqr_python import TrajOptLQRPython
    alg = mdgps({"step_rule": rule, "min_step_mult": 0.01, "max_step_mult": 10.0})
    alg.M = len(conds)
    alg.traj_opt = TrajOptLQRPython({})
    alg.prev, alg.cur = [], []
    for d, mult in zip(conds, step_mults):
        items = {}
        for when in ("prev", "cur"):
            it = IterationData()
            it.traj_info = traj_info(*(d[f"{when}_{n}"] for n in
                                       ("Fm", "fv", "dyn_covar", "x0mu", "x0sigma", "Cm", "cv", "cc")))
            it.pol_info = policy_info(*(d[f"{when}_{n}"] for n in
                                        ("pol_K", "pol_k", "pol_S", "chol_pol_S")))
            it.cs = d[f"{when}_cs"]
            it.step_mult = mult
            items[when] = it
        items["prev"].new_traj_distr = LinearGaussianPolicy(
            d["new_K"], d["new_k"], d["new_pol_covar"], d["new_chol_pol_covar"],
            d["new_inv_pol_covar"])
        alg.prev.append(items["prev"])
        alg.cur.append(items["cur"])
    est = {"prev_laplace": [], "prev_predicted": [], "cur_laplace": [], "prev_mc": [], "cur_mc": []}
    for p, c in zip(alg.prev, alg.cur):
        est["prev_laplace"].append(float(alg.traj_opt.estimate_cost(p.pol_info.traj_distr(), p.traj_info).sum()))
        est["prev_predicted"].append(float(alg.traj_opt.estimate_cost(p.new_traj_distr, p.traj_info).sum()))
        est["cur_laplace"].append(float(alg.traj_opt.estimate_cost(c.pol_info.traj_distr(), c.traj_info).sum()))
        est["prev_mc"].append(float(p.cs.mean(axis=0).sum()))
        est["cur_mc"].append(float(c.cs.mean(axis=0).sum()))
    alg._stepadjust()
    return [float(c.step_mult) for c in alg.cur], est


def ratio_of(est, rule):
    """The multiplier ratio the estimates give (to pick inputs whose ratio is not clamped)."""
    prev = np.mean(est["prev_laplace"] if rule == "laplace" else est["prev_mc"])
    cur = np.mean(est["cur_laplace"] if rule == "laplace" else est["cur_mc"])
    pred, act = prev - np.mean(est["prev_predicted"]), prev - cur
    return pred / (2.0 * max(1e-4, pred - act))


def case_stepadjust(rule, case_id):
    """The first draw (from case_id's seed on) whose ratio lies strictly inside (0.1, 5)."""
    for attempt in range(1000):
        g = rng(case_id + 100 * attempt)
        conds = [condition_inputs(g, 0.0), condition_inputs(g, 0.0)]
        step_mults = [1.0, 2.5]
        _, est = stepadjust(conds, step_mults, rule)
        if not 0.12 < ratio_of(est, rule) < 4.5:
            continue
        new_mults, est = stepadjust(conds, step_mults, rule)
        inputs = {"step_rule": rule, "min_step_mult": 0.01, "max_step_mult": 10.0,
                  "step_mult": step_mults,
                  "conditions": [lists(c) for c in conds]}
        name = "mdgps_stepadjust" + ("" if rule == "laplace" else "_mc")
        return name, {
            "source": f"cbfinn/gps {COMMIT}, python/gps/algorithm/algorithm_mdgps.py:AlgorithmMDGPS._stepadjust",
            "config": {"kind": "mdgps_stepadjust", "T": T, "dX": DX, "dU": DU, "M": 2,
                       "input_seed": [BASE_SEED, case_id + 100 * attempt, 0],
                       "versions": versions(),
                       "also_uses": ["Algorithm._set_new_mult", "TrajOptLQRPython.estimate_cost",
                                     "TrajOptLQRPython.forward", "PolicyInfo.traj_distr"]},
            "inputs": inputs,
            "outputs": {"step_mult": new_mults, "estimates": est,
                        "ratio": float(ratio_of(est, rule))},
        }
    raise RuntimeError("no draw with an unclamped ratio")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--gps-src", required=True, help="cbfinn/gps's python/ folder")
    parser.add_argument("--out", default=os.path.join(
        os.path.dirname(__file__), "..", "crates", "lfd-core", "tests", "reference", "mdgps"))
    args = parser.parse_args()
    sys.path.insert(0, args.gps_src)
    install_shims()
    os.makedirs(args.out, exist_ok=True)
    cases = [("mdgps_compute_costs", case_compute_costs()), ("mdgps_dgd", case_dgd()),
             case_stepadjust("laplace", 3), case_stepadjust("mc", 4)]
    for name, case in cases:
        path = os.path.join(args.out, f"{name}_small.json")
        with open(path, "w") as f:
            json.dump(case, f, indent=1)
            f.write("\n")
        print(path)


if __name__ == "__main__":
    main()
