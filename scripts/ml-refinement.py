#!/usr/bin/env python3
"""Maximum-likelihood (prediction-error) refinement of one §3.9 run's model.

An experiment, not part of lpvsid: it asks whether a lower-variance
estimator of the same model class would lift the wind turbine's side-ward
tower velocity (output y3, ẋ_sw) above 90 % in the runs where lpvsid's
subspace model falls below it. It needs NumPy only.

    lpvsid generate --case wind-turbine --seed 1 --run 11 --out wt11
    lpvsid montecarlo --case wind-turbine --runs 100 --seed 1 --shard 11/100 --out wt11/mc.jsonl
    python3 scripts/ml-refinement.py wt11 [--iterations 5] [--fixed-frame]

The model class is lpvsid's: x+ = A x + B(µ) u + K(µ) e, y = C(µ) x + D(µ) u + e,
A constant, B, C, D, K affine in µ = [1, φ1, φ2]. Starting from the run's
model (in unit-variance channels), Levenberg–Marquardt minimises
Σ_k e_kᵀ W e_k over every entry, with W the inverse of the current
innovations' covariance, re-estimated after every step (the Gaussian
likelihood with unknown covariance). The data's only disturbance is the
wind on the three blade moments, so the true innovation covariance has
rank 3 and W's eigenvalues are floored at 1e-12 of the largest. The
Jacobian is by forward differences, all parameters simulated at once.
`--fixed-frame` holds C and D of the three fixed-frame outputs (Ω_ge, ẋ_fa,
ẋ_sw) constant and D of those rows at zero, as the physics has them.

After each step it prints the closed-loop validation VAF (the case's:
u = r + F y on the run's validation record, without wind) and the moduli
@ angles of A's eigenvalues (one of each conjugate pair).
"""
import argparse
import json

import numpy as np

SKIP = 100  # samples left out of the criterion while the predictor's start transient decays


def read_csv(path, prefix):
    data = np.genfromtxt(path, delimiter=",", names=True)
    return np.array([data[n] for n in data.dtype.names if n.startswith(prefix) and n[len(prefix):].isdigit()])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument("--period", type=int, default=35)
    ap.add_argument("--fixed-frame", action="store_true")
    ap.add_argument("--from-truth", type=int, default=0, metavar="STEPS",
                    help="start from the true system (true-model.json) with K = 0, and take STEPS steps in K alone first")
    a = ap.parse_args()
    d = a.run_dir
    u, y, mu = (read_csv(d + "/train.csv", p) for p in ("u", "y", "mu"))
    yv, muv = read_csv(d + "/validation.csv", "y"), read_csv(d + "/validation.csv", "mu")
    rv = read_csv(d + "/validation-reference.csv", "r")
    feedback = np.array(json.load(open(d + "/controller.json"))["F"])
    model = json.loads(open(d + "/mc.jsonl").readline())["model"]
    A = np.array(model["A"])[0]
    B, C, D, K = (np.array(model[k]) for k in "BCDK")
    if a.from_truth:
        truth = json.load(open(d + "/true-model.json"))
        A, B, C = np.array(truth["A"])[0], np.array(truth["B"]), np.array(truth["C"])
        D[:], K[:] = 0, 0
        D[0] = np.array(truth["D"])[0]
    n, l = A.shape[0], y.shape[0]
    per, samples = a.period, u.shape[1]
    mup = mu[:, :per]
    assert np.allclose(mu[:, per : 2 * per], mup), "the scheduling must be periodic with --period"

    # Unit-variance channels, as lpvsid's `--scale` identifies.
    su, sy = u.std(axis=1), y.std(axis=1)
    us, ys = u / su[:, None], y / sy[:, None]
    B, C, K = B * su, C / sy[:, None], K * sy
    D = D / sy[:, None] * su
    c_free, d_free = np.ones_like(C), np.ones_like(D)
    if a.fixed_frame:
        c_free[1:, 0:3, :] = 0
        d_free[:, 0:3, :] = 0
        if D.shape[0] > 1:
            d_free[1:] = 0
    C, D = C * c_free, D * d_free
    sizes = [A.size, B.size, C.size, D.size, K.size]
    shapes = [A.shape, B.shape, C.shape, D.shape, K.shape]

    def pack(*xs):
        return np.concatenate([x.ravel() for x in xs])

    def unpack(th):  # th: (S, P) -> per-set matrices
        o = np.cumsum([0] + sizes)
        return [th[:, o[i] : o[i + 1]].reshape((th.shape[0],) + shapes[i]) for i in range(5)]

    def residuals(th):  # the one-step innovations of every parameter set: (samples, S, l)
        Aa, Ba, Ca, Da, Ka = unpack(th)
        # a constant part (one component, as a constant D has) takes µ's first entry, 1
        mix = lambda X: np.einsum("ip,si...->ps...", mup[: X.shape[1]], X)
        Bp, Cp, Dp, Kp = mix(Ba), mix(Ca), mix(Da), mix(Ka)
        E = np.empty((samples, th.shape[0], l))
        X = np.zeros((th.shape[0], n, 1))
        for k in range(samples):
            p, uk = k % per, us[:, k]
            e = ys[:, k][None, :, None] - Cp[p] @ X - (Dp[p] @ uk)[:, :, None]
            E[k] = e[:, :, 0]
            X = Aa @ X + (Bp[p] @ uk)[:, :, None] + Kp[p] @ e
        return E

    def whitener(E):  # (W^½, the innovations' covariance eigenvalues)
        w, V = np.linalg.eigh(np.cov(E[SKIP:].T))
        return V @ np.diag(np.maximum(w, 1e-12 * w.max()) ** -0.5) @ V.T, w

    def cost(E, Wh):
        return np.sum((E[SKIP:] @ Wh.T) ** 2) if np.all(np.isfinite(E)) else np.inf

    def report(th, tag):
        Aa, Ba, Ca, Da, _ = (x[0] for x in unpack(th[None]))
        Bu, Cu, Du = Ba / su, Ca * sy[:, None], Da * sy[:, None] / su
        x, Y = np.zeros(n), np.zeros_like(yv)
        for k in range(rv.shape[1]):
            mk = muv[:, k]
            Ck, Bk = np.tensordot(mk, Cu, 1), np.tensordot(mk, Bu, 1)
            Dk = np.tensordot(mk[: Du.shape[0]], Du, 1)
            yk = np.linalg.solve(np.eye(l) - Dk @ feedback, Ck @ x + Dk @ rv[:, k])
            Y[:, k] = yk
            x = Aa @ x + Bk @ (rv[:, k] + feedback @ yk)
        vaf = np.maximum(0, 100 * (1 - np.var(yv - Y, axis=1) / np.var(yv, axis=1)))
        poles = sorted((z for z in np.linalg.eigvals(Aa) if z.imag >= 0), key=lambda z: -abs(z))
        print(tag, "VAF", np.round(vaf, 2), " ".join("%.6f@%.4f" % (abs(z), np.angle(z)) for z in poles), flush=True)

    th = pack(A, B, C, D, K)
    free = np.flatnonzero(pack(np.ones_like(A), np.ones_like(B), c_free, d_free, np.ones_like(K)))
    E = residuals(th[None])[:, 0, :]
    Wh, _ = whitener(E)
    c, lam = cost(E, Wh), 1e-3
    report(th, "start")
    all_free = free
    for it in range(a.from_truth + a.iterations):
        free = all_free if it >= a.from_truth else np.arange(th.size - K.size, th.size)
        h = 1e-6 * np.maximum(np.abs(th[free]), 1e-2)
        sets = np.repeat(th[None], free.size + 1, axis=0)
        sets[1 + np.arange(free.size), free] += h
        E = residuals(sets)
        r0 = (E[SKIP:, 0, :] @ Wh.T).ravel()
        J = np.stack([((E[SKIP:, j + 1, :] @ Wh.T).ravel() - r0) / h[j] for j in range(free.size)], axis=1)
        del E
        g, H = J.T @ r0, J.T @ J
        del J
        while lam < 1e6:
            step = np.zeros_like(th)
            step[free] = -np.linalg.solve(H + lam * np.diag(np.diag(H)), g)
            En = residuals((th + step)[None])[:, 0, :]
            cn = cost(En, Wh)
            if cn < c:
                th, lam = th + step, max(lam / 3, 1e-7)
                break
            lam *= 4
        else:
            print("no step lowers the criterion: stopped")
            break
        Wh, eig = whitener(En)
        c = cost(En, Wh)
        report(th, "step %d" % (it + 1))
        # the three smallest are the noise-free channels', the rest the moments'
        print("   innovation covariance eigenvalues", " ".join("%.1e" % v for v in eig),
              "; log det of the moments' part %.6f" % np.sum(np.log(eig[3:])), flush=True)


if __name__ == "__main__":
    main()
