#!/usr/bin/env python3
"""Turns `rt bench --json --embree` output (one JSON object per line, any number of files) into the
Markdown tables of docs/performance.md: Mrays/s per ray kind and engine, and rt's ratios."""
import json
import sys

rows = {}
for path in sys.argv[1:]:
    for line in open(path):
        d = json.loads(line)
        rows.setdefault((d["scene"], d["threads"], d["kind"]), {})[d["engine"]] = d

def g(e, name):
    return e[name]["mrays_per_s"] if name in e else float("nan")

print("| scene | threads | kind | rt-packet | rt-scalar | embree-1 | embree-8 incoherent | embree-8 coherent "
      "| rt / embree-8 | rt / embree-1 | rt / scalar | agreement (strict) |")
print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
order = {"primary": 0, "shadow": 1, "reflection": 2}
for (scene, threads, kind) in sorted(rows, key=lambda k: (k[0], k[1], order[k[2]])):
    e = rows[(scene, threads, kind)]
    rt = g(e, "rt-packet")
    e8 = g(e, "embree-8")  # the faster of the two context flags
    a = e["rt-packet"].get("agreement", float("nan")) * 100
    s = e["rt-packet"].get("strict_agreement", float("nan")) * 100
    name = scene.replace("tests/conformance/scenes/", "")
    print(f"| {name} | {threads} | {kind} | {rt:.2f} | {g(e, 'rt-scalar'):.2f} | {g(e, 'embree-1'):.2f} "
          f"| {g(e, 'embree-8-incoherent'):.2f} | {g(e, 'embree-8-coherent'):.2f} | {rt / e8:.2f} | "
          f"{rt / g(e, 'embree-1'):.2f} | {rt / g(e, 'rt-scalar'):.2f} | {a:.4f}% ({s:.4f}%) |")
