#!/usr/bin/env python3
"""Fits the logistic models of the suspicion score (core/src/labels/suspicion.rs, `CLASS_MODELS`), one
per task class, on a TRAINING set only: the output of `lilac labels rank --json` on synthetic sets
generated with seeds used for nothing else. The models in the code were fitted on

    lilac synth --out /tmp/fit --episodes 3000 --seed 7117
    lilac labels rank --data /tmp/fit --json > /tmp/fit.json
    python3 scripts/fit-suspicion.py /tmp/fit.json --out core/src/labels/suspicion/weights.rs
    cargo fmt

Plain Python (no NumPy). The inputs are the episodes' `model_inputs` (the Rust side computes them, so
there is one implementation of the features), the target is "the recorded category is not ok".
Episodes the hard rules already flag (no arrow, degenerate, off image) are left out. Per class:
standardised inputs, L2-regularised logistic regression by Newton's method (`--l2`, in units of the
summed log-loss); a class with fewer than `--min-rows` rows or only one outcome gets the model fitted
on all classes together. Weights are written in the raw input scale.
"""
import argparse
import json
import math

CLASSES = ["pick", "place", "push_left", "push_right", "rotate", "open_drawer", "close_drawer", "other"]
HARD = {"no_arrow", "degenerate", "off_image"}


def solve(a, b):
    """Solves a x = b (Gaussian elimination with partial pivoting)."""
    n = len(b)
    m = [row[:] + [b[i]] for i, row in enumerate(a)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[p] = m[p], m[c]
        piv = m[c][c]
        if abs(piv) < 1e-12:
            continue
        for r in range(n):
            if r != c:
                f = m[r][c] / piv
                if f:
                    for k in range(c, n + 1):
                        m[r][k] -= f * m[c][k]
    return [m[i][n] / m[i][i] if abs(m[i][i]) > 1e-12 else 0.0 for i in range(n)]


def fit(rows, l2):
    """Returns (bias, weights) in the raw scale."""
    k = len(rows[0][0])
    n = len(rows)
    mean = [sum(r[0][i] for r in rows) / n for i in range(k)]
    std = [math.sqrt(sum((r[0][i] - mean[i]) ** 2 for r in rows) / n) for i in range(k)]
    live = [i for i in range(k) if std[i] > 1e-9]
    xs = [[1.0] + [(r[0][i] - mean[i]) / std[i] for i in live] for r in rows]
    ys = [r[1] for r in rows]
    d = len(live) + 1
    w = [0.0] * d
    for _ in range(30):
        g = [l2 * w[j] if j else 0.0 for j in range(d)]
        h = [[(l2 if (i == j and i) else 0.0) for j in range(d)] for i in range(d)]
        for x, y in zip(xs, ys):
            z = sum(wi * xi for wi, xi in zip(w, x))
            z = max(-30.0, min(30.0, z))
            p = 1.0 / (1.0 + math.exp(-z))
            s = p * (1.0 - p)
            for i in range(d):
                g[i] += (p - y) * x[i]
                si = s * x[i]
                row = h[i]
                for j in range(i, d):
                    row[j] += si * x[j]
        for i in range(d):
            for j in range(i):
                h[i][j] = h[j][i]
            h[i][i] += 1e-9
        step = solve(h, g)
        w = [wi - si for wi, si in zip(w, step)]
        if max(abs(v) for v in step) < 1e-8:
            break
    raw = [0.0] * k
    bias = w[0]
    for j, i in enumerate(live):
        raw[i] = w[j + 1] / std[i]
        bias -= w[j + 1] * mean[i] / std[i]
    return bias, raw


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train", nargs="+", help="`lilac labels rank --json` outputs of training sets")
    ap.add_argument("--out", help="write the Rust weights file here")
    ap.add_argument("--l2", type=float, default=0.3, help="chosen on the validation seed 5353")
    ap.add_argument("--min-rows", type=int, default=40)
    a = ap.parse_args()
    rows = {c: [] for c in CLASSES}
    for path in a.train:
        for e in json.load(open(path))["episodes"]:
            if e["truth"] is None or any(r["signal"] in HARD for r in e["reasons"]):
                continue
            cls = e["features"].get("class") or "other"
            rows[cls].append((e["model_inputs"], 0.0 if e["truth"] == "ok" else 1.0))
    everything = [r for c in CLASSES for r in rows[c]]
    global_model = fit(everything, a.l2)
    models = []
    for c in CLASSES:
        r = rows[c]
        wrong = int(sum(y for _, y in r))
        if len(r) >= a.min_rows and 0 < wrong < len(r):
            models.append(fit(r, a.l2))
            how = "own model"
        else:
            models.append(global_model)
            how = "model of all classes"
        print(f"{c:<13} {len(r):>5} episodes, {wrong:>4} wrong: {how}")
    text = [
        "//! Fitted by `scripts/fit-suspicion.py` (do not edit by hand): one logistic model per task class,",
        "//! in the order of [`crate::labels::cues::TaskClass::ALL`], `(bias, weights)` over",
        "//! [`super::logistic_features`].",
        "",
        "use super::FEATURE_COUNT;",
        "",
        "pub const CLASS_MODELS: [(f64, [f64; FEATURE_COUNT]); 8] = [",
    ]
    for c, (b, w) in zip(CLASSES, models):
        text.append(f"    // {c}")
        text.append(f"    ({b:.6}, [{', '.join(f'{v:.6}' for v in w)}]),")
    text.append("];")
    out = "\n".join(text) + "\n"
    if a.out:
        open(a.out, "w").write(out)
        print("wrote", a.out)
    else:
        print(out)


if __name__ == "__main__":
    main()
