#!/usr/bin/env python3
"""Regenerates the parameter table of docs/parameters.md from `comand --print-params`.

    scripts/gen-parameters-doc.py build/bin/comand
"""
import re
import subprocess
import sys

comand = sys.argv[1] if len(sys.argv) > 1 else "build/bin/comand"
out = subprocess.run([comand, "--print-params"], capture_output=True, text=True, check=True).stdout
rows, stack = [], []
for line in out.splitlines():
    if line.startswith("#") or not line.strip():
        continue
    indent = (len(line) - len(line.lstrip())) // 2
    key, rest = re.match(r"([A-Za-z_0-9]+):\s*(.*)", line.strip()).groups()
    stack = stack[:indent]
    if not rest:
        stack.append(key)
        continue
    value, _, comment = rest.partition("  # ")
    bounds, _, doc = comment.partition("; ")
    rows.append((".".join(stack + [key]), value, bounds, doc.replace("|", "/")))
path = "docs/parameters.md"
text = open(path).read()
head = text[: text.index("| name | default | range | doc |")]
table = "| name | default | range | doc |\n|---|---|---|---|\n"
table += "".join(f"| `{n}` | {v} | {b} | {d} |\n" for n, v, b, d in rows)
open(path, "w").write(head + table)
print(f"{len(rows)} parameters")
