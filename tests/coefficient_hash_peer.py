#!/usr/bin/env python3
"""An independent reader of fogcal coefficient files (docs/coefficient-file.md §Canonical form):
the canonical form and its SHA-256, written from the page alone with Python's standard library.
Prints the content_sha256 it computes and exits 0 when it equals the file's, 1 otherwise."""
import hashlib
import json
import math
import sys


def canonical(v):
    if isinstance(v, dict):
        return "{" + ",".join(json.dumps(k, ensure_ascii=False) + ":" + canonical(v[k]) for k in sorted(v)) + "}"
    if isinstance(v, list):
        return "[" + ",".join(canonical(x) for x in v) + "]"
    if v is True:
        return "true"
    if v is False:
        return "false"
    if v is None:
        return "null"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "null"
        if v == 0.0:
            return "0"
        return "%.17g" % v
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    raise TypeError(type(v))


def main():
    with open(sys.argv[1], "rb") as f:
        doc = json.loads(f.read().decode("utf-8"))
    stated = doc.pop("content_sha256")
    computed = hashlib.sha256(canonical(doc).encode("utf-8")).hexdigest()
    print(computed)
    return 0 if computed == stated else 1


if __name__ == "__main__":
    sys.exit(main())
