"""Start-up cost: wall time of a fresh interpreter importing the package or running the CLI.

    python benchmarks/bench_startup.py [--repeats 7]

Each row is the median wall time of ``--repeats`` fresh processes (the first, which may fill
the file cache, is discarded). The baseline row is an empty ``python -c pass``, measured in the
same run, so the ratio column shows the package's own share on a machine whose load varies.
The heavy libraries each command loaded are listed (``tests/test_imports.py`` asserts which
ones may not be). ``--profile`` prints ``python -X importtime``'s largest cumulative entries
for ``import rocsafe_dbn.simulation``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HEAVY = ("scipy", "numba", "matplotlib", "pgmpy", "ortools", "pyvrp", "dask", "shapely",
         "pyproj", "folium", "networkx", "numpy", "tqdm")

CASES = {
    "python -c pass": "pass",
    "import rocsafe_dbn": "import rocsafe_dbn",
    "rocsafe-dbn --help": ("from rocsafe_dbn.cli.main import main\n"
                           "try:\n    main(['--help'])\nexcept SystemExit:\n    pass"),
    "rocsafe-dbn simulate --help": ("from rocsafe_dbn.cli.main import main\n"
                                    "try:\n    main(['simulate', '--help'])\nexcept SystemExit:\n"
                                    "    pass"),
    "import rocsafe_dbn.simulation": "import rocsafe_dbn.simulation",
    "import numpy (for scale)": "import numpy",
}


def run_once(code: str) -> tuple[float, list[str]]:
    script = (f"import sys\n{code}\nimport json\n"
              "sys.stderr.write('\\n' + json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          check=True)
    elapsed = time.perf_counter() - start
    modules = json.loads(done.stderr.splitlines()[-1])
    return elapsed, [m for m in modules if m in HEAVY]


def profile(module: str, top: int = 15) -> None:
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {module}"],
                          capture_output=True, text=True, check=True)
    rows = []
    for line in done.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, cumulative, name = line[len("import time:"):].split("|")
            if cumulative.strip().isdigit():
                rows.append((int(cumulative), name.rstrip()))
    print(f"\npython -X importtime -c 'import {module}': largest cumulative (ms)")
    for micros, name in sorted(rows, reverse=True)[:top]:
        print(f"  {micros / 1000:8.1f}  {name}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}; "
          f"{args.repeats} processes per row, median wall time")
    base = None
    print(f"{'command':32s} {'wall s':>8s} {'x pass':>7s}  heavy modules loaded")
    for label, code in CASES.items():
        run_once(code)  # warm the file cache
        times, heavy = [], []
        for _ in range(args.repeats):
            elapsed, heavy = run_once(code)
            times.append(elapsed)
        median = statistics.median(times)
        base = median if base is None else base
        print(f"{label:32s} {median:8.3f} {median / base:7.2f}  {', '.join(heavy) or '-'}")
    if args.profile:
        profile("rocsafe_dbn.simulation")


if __name__ == "__main__":
    main()
