#!/usr/bin/env python3
"""Turns `rt bench --json --embree` output (one JSON object per line, any number of files) into the
Markdown tables of docs/performance-log.md (and of docs/performance.md, which copies the latest):
Mrays/s per ray kind and engine, and rt's ratios to each Embree path measured in the same run (8-
and 16-wide, robust and default mode)."""
import json
import os
import sys

rows = {}
for path in sys.argv[1:]:
    for line in open(path):
        d = json.loads(line)
        rows.setdefault((d["scene"], d["threads"], d["kind"]), {})[d["engine"]] = d

def g(e, name):
    return e[name]["mrays_per_s"] if name in e else float("nan")

def other(e, width):
    """The other Embree mode's best figure: default beside robust, or robust beside default."""
    for mode in ("default", "robust"):
        if f"embree-{mode}-{width}" in e:
            return g(e, f"embree-{mode}-{width}")
    return float("nan")

print("| scene | threads | kind | rt-packet | rt-scalar | embree-1 | embree-8 | embree-16 | other-8 | other-16 "
      "| rt / e8 | rt / e16 | rt / o8 | rt / o16 | rt / scalar | agreement (strict) |")
print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
order = {"primary": 0, "shadow": 1, "reflection": 2}
for (scene, threads, kind) in sorted(rows, key=lambda k: (k[0], k[1], order[k[2]])):
    e = rows[(scene, threads, kind)]
    rt = g(e, "rt-packet")
    e8, e16 = g(e, "embree-8"), g(e, "embree-16")  # each the faster of the two context flags
    o8, o16 = other(e, 8), other(e, 16)
    a = e["rt-packet"].get("agreement", float("nan")) * 100
    s = e["rt-packet"].get("strict_agreement", float("nan")) * 100
    name = os.path.basename(scene)
    print(f"| {name} | {threads} | {kind} | {rt:.2f} | {g(e, 'rt-scalar'):.2f} | {g(e, 'embree-1'):.2f} "
          f"| {e8:.2f} | {e16:.2f} | {o8:.2f} | {o16:.2f} | {rt / e8:.2f} | {rt / e16:.2f} | {rt / o8:.2f} "
          f"| {rt / o16:.2f} | {rt / g(e, 'rt-scalar'):.2f} | {a:.4f}% ({s:.4f}%) |")

# The packings no default uses and the AVX-512 kernels (`rt-packet-avx512`, default packings), as a
# share of the default x86-64-v3 groups' Mrays/s in the same run.
print()
print("| scene | threads | kind | rt-packet (groups) | sorted | plain | unpacked | avx512 | sorted / groups "
      "| plain / groups | unpacked / groups | avx512 / v3 |")
print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
for (scene, threads, kind) in sorted(rows, key=lambda k: (k[0], k[1], order[k[2]])):
    e = rows[(scene, threads, kind)]
    rt = g(e, "rt-packet")
    p = [g(e, n) for n in ("rt-packet-sorted", "rt-packet-plain", "rt-unpacked", "rt-packet-avx512")]
    name = os.path.basename(scene)
    print(f"| {name} | {threads} | {kind} | {rt:.2f} | " + " | ".join(f"{x:.2f}" for x in p) + " | "
          + " | ".join(f"{x / rt:.2f}" for x in p) + " |")

# Runs with --scaling: rt-packet on N threads against one thread, timed in the same repeats.
scaled = [(k, e["rt-packet"]) for k, e in rows.items() if "scaling" in e.get("rt-packet", {})]
if scaled:
    print()
    print("| scene | threads | kind | rt-packet | on 1 thread | N / 1 (best) | N / 1 (median) |")
    print("| --- | --- | --- | ---: | ---: | ---: | ---: |")
    for (scene, threads, kind), p in sorted(scaled, key=lambda x: (x[0][0], x[0][1], order[x[0][2]])):
        print(f"| {os.path.basename(scene)} | {threads} | {kind} | {p['mrays_per_s']:.2f} "
              f"| {p['one_thread_mrays_per_s']:.2f} | {p['scaling']:.2f} | {p['median_scaling']:.2f} |")
