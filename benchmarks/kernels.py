"""The structure kernels of one PEM block step, separate passes against the fused step
(not a test).

    python benchmarks/kernels.py [STEP]     the arrays of the STEP-th block step (default 10)

A short default PEM run (one worker) is stopped at its STEP-th block step and the arrays of
that step are kept: K, C, the states u, v, a of the block's window, the predictor
coefficients and the factor of S.  On them the script times, with one thread (the minimum
of 15 calls each):

- the separate passes of the sixth round: the predictors and −(K u + C v) into a new array,
  the forward substitution with its gather into the factor's order, the backward one with
  its scatter, the correctors, the sum over a;
- the fused step of the seventh round: the same sweep written into the factor's buffer,
  the forward substitution in place, the backward one with the correctors and the sum;
- the fused kernels' cost per column for 33 … all of the block's columns.

docs/performance.md (seventh round) quotes its numbers.
"""

import sys
import time

import numpy as np

import modaltsb.solvers.coupled as coupled
import modaltsb.solvers.products as products
import modaltsb.solvers.triangular as triangular
from modaltsb.case import load_case
from modaltsb.solvers.pem import run_pem
from modaltsb.threads import blas_threads


class _Captured(Exception):
    pass


def capture(step: int) -> dict:
    """The arrays of the ``step``-th block step of the default PEM (one worker)."""
    seen: dict = {"n": 0}
    fill = coupled.predict_internal
    begin = triangular.TriangularFactor.begin

    def predict(K, C, u, v, a, *c, into=None):
        seen["state"] = (K, C, u.copy(), v.copy(), a.copy(), c)
        return fill(K, C, u, v, a, *c, into=into)

    def on_begin(self, k):
        seen["n"] += 1
        if seen["n"] == step + 1:          # the step's states were seen just before
            seen["factor"] = self
            raise _Captured
        return begin(self, k)

    coupled.predict_internal = predict
    triangular.TriangularFactor.begin = on_begin
    try:
        run_pem(load_case(overrides={"analysis.method": "pem", "analysis.workers": 1,
                                     "analysis.duration": (step + 5) * 5e-4}))
    except _Captured:
        pass
    finally:
        coupled.predict_internal = fill
        triangular.TriangularFactor.begin = begin
    K, C, u, v, a, c = seen["state"]
    return {"K": K, "C": C, "u": u, "v": v, "a": a, "c": c, "f": seen["factor"]}


def _best(fn, repeat: int = 15) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * min(times)


def kernels(d: dict, k: int | None = None) -> tuple[dict, dict]:
    """Milliseconds of each kernel of the separate passes and of the fused step."""
    K, C, f = d["K"], d["C"], d["f"]
    u, v, a = (np.ascontiguousarray(x[:, :k]) for x in (d["u"], d["v"], d["a"]))
    n, k = u.shape
    c_uv, c_ua, c_va = d["c"]
    c_u, c_v = 0.25 * 5e-4 ** 2, 0.5 * 5e-4
    n_ch, m = triangular._chunks(k)
    w = np.empty((n_ch, n, m))
    g = np.empty_like(u)
    plain = np.arange(n)
    Kp, Cp = (K.indptr, K.indices, K.data), (C.indptr, C.indices, C.data)
    separate = {
        "predictors and -(K u + C v) into g": lambda: products._predict_internal(
            *Kp, *Cp, u, v, a, c_uv, c_ua, c_va, plain, g.reshape(1, n, k)),
        "forward with the gather of g": lambda: triangular._forward_staged(
            *f._L, f._q_in, g, w),
        "backward with the scatter": lambda: triangular._backward_staged(
            *f._U, f._dinv, f._q_out, w, a),
        "correctors": lambda: products._correct(u.reshape(-1), v.reshape(-1), a.reshape(-1),
                                                c_u, c_v),
        "sum over a": lambda: np.sum(a),
    }
    fused = {
        "predictors and -(K u + C v) into the buffer": lambda: products._predict_internal(
            *Kp, *Cp, u, v, a, c_uv, c_ua, c_va, f._pin, w),
        "forward in place": lambda: triangular._lower_chunks(*f._L, w),
        "backward with the correctors and the sum": lambda: triangular._backward_correct(
            *f._U, f._dinv, f._q_out, w, a, u, v, c_u, c_v),
    }
    return ({name: _best(fn) for name, fn in separate.items()},
            {name: _best(fn) for name, fn in fused.items()})


def main(step: int = 10) -> None:
    """Capture the arrays of one block step and print the kernels' times."""
    d = capture(step)
    n, k = d["u"].shape
    print(f"block step {step}: {n} window rows x {k} columns, nnz K {d['K'].nnz}, "
          f"nnz C {d['C'].nnz}, nnz L {len(d['f']._L[2])}")
    with blas_threads(1):
        separate, fused = kernels(d)
        for title, times in (("separate passes", separate), ("fused step", fused)):
            print(f"{title}: {sum(times.values()):.2f} ms")
            for name, ms in times.items():
                print(f"    {name:48s} {ms:7.2f} ms")
        for cols in sorted({33, 66, 132, 264, k}):
            if cols <= k:
                ms = sum(kernels(d, cols)[1].values())
                print(f"fused, {cols:4d} columns: {ms:7.2f} ms, {1e3 * ms / cols:6.1f} us "
                      f"per column")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
