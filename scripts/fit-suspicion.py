#!/usr/bin/env python3
"""Fits the logistic weights of the suspicion score (core/src/labels/suspicion.rs, `LOGISTIC`) on a
TRAINING set only: the output of `lilac labels rank --json` on a synthetic set generated with a seed used
for nothing else (the weights in the code were fitted on `lilac synth --episodes 400 --seed 7117`).

    lilac synth --out /tmp/fit --episodes 400 --seed 7117
    lilac labels rank --data /tmp/fit --json > /tmp/fit.json
    python3 scripts/fit-suspicion.py /tmp/fit.json

Plain Python (no NumPy): standardised features, L2-regularised logistic regression by gradient descent.
Prints the weights in the raw feature scale, ready to paste. Episodes the hard rules already flag (no
arrow, degenerate, off image) are left out of the fit.
"""
import json
import math
import sys


def features(f):
    """Must match `logistic_features` in suspicion.rs."""
    def g(k, default=0.0):
        v = f.get(k)
        return default if v is None else v
    ramp = lambda x, lo, hi: min(max((x - lo) / (hi - lo), 0.0), 1.0)
    lb = math.log(min(max(g("length_over_box", 1.0), 0.01), 10.0))
    li = math.log(min(max(g("length_over_implied", 1.0), 0.01), 10.0))
    conf = ramp(g("implied_length_px"), 2.0, 8.0)
    return [
        min(g("start_outside_rel"), 2.0),
        lb,
        lb * lb,
        li * conf,
        g("cos_implied") * conf,
        min(g("end_rel"), 3.0) * conf,
        g("against_verb"),
        min(g("change_rel"), 3.0),
    ]


def main():
    d = json.load(open(sys.argv[1]))
    hard = {"no_arrow", "degenerate", "off_image"}
    rows = []
    for e in d["episodes"]:
        if e["truth"] is None or any(r["signal"] in hard for r in e["reasons"]):
            continue
        rows.append((features(e["features"]), 1.0 if e["truth"] != "ok" else 0.0))
    k = len(rows[0][0])
    mean = [sum(r[0][i] for r in rows) / len(rows) for i in range(k)]
    std = [max(1e-9, math.sqrt(sum((r[0][i] - mean[i]) ** 2 for r in rows) / len(rows))) for i in range(k)]
    xs = [[(r[0][i] - mean[i]) / std[i] for i in range(k)] for r in rows]
    ys = [r[1] for r in rows]
    w = [0.0] * k
    b = 0.0
    lam, lr = 1e-2, 0.5
    for _ in range(3000):
        gw = [lam * wi for wi in w]
        gb = 0.0
        for x, y in zip(xs, ys):
            z = b + sum(wi * xi for wi, xi in zip(w, x))
            p = 1.0 / (1.0 + math.exp(-z))
            for i in range(k):
                gw[i] += (p - y) * x[i] / len(xs)
            gb += (p - y) / len(xs)
        w = [wi - lr * gi for wi, gi in zip(w, gw)]
        b -= lr * gb
    raw_w = [w[i] / std[i] for i in range(k)]
    raw_b = b - sum(w[i] * mean[i] / std[i] for i in range(k))
    print(f"{len(rows)} episodes, {int(sum(ys))} wrong")
    print("bias:", repr(round(raw_b, 4)))
    print("weights:", [round(v, 4) for v in raw_w])


if __name__ == "__main__":
    main()
