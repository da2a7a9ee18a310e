"""Reference figures for pinch-pipeline's run statistics, from scipy.

Reads a JSON list of cases from stdin: {"successes", "trials", "confidence"} for a Wilson
interval, {"b", "c"} for an exact McNemar test. Writes one JSON result per case: [low, high] from
`binomtest(k, n).proportion_ci(confidence, "wilson")`, or the p-value of
`binomtest(min(b, c), b + c, 0.5)` (two-sided).
"""

import json
import sys

from scipy.stats import binomtest


def main() -> None:
    out = []
    for case in json.load(sys.stdin):
        if "trials" in case:
            ci = binomtest(case["successes"], case["trials"]).proportion_ci(case["confidence"], "wilson")
            out.append([float(ci.low), float(ci.high)])
        else:
            b, c = case["b"], case["c"]
            out.append(1.0 if b + c == 0 else float(binomtest(min(b, c), b + c, 0.5).pvalue))
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
