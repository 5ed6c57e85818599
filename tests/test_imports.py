"""What importing the package and starting the command line load, read from a clean interpreter.

Each case runs in a fresh subprocess (this test process has long since imported everything) and
reports ``sys.modules`` after the import or command; the heavy libraries must not be among them
until a command needs them. Times are not asserted: ``benchmarks/bench_startup.py`` prints them.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# Libraries that cost tenths of a second or more to import; loaded only by what needs them.
HEAVY = ("scipy", "numba", "llvmlite", "matplotlib", "pgmpy", "ortools", "pyvrp", "dask",
         "distributed", "shapely", "pyproj", "folium", "networkx", "pandas", "fastapi",
         "uvicorn", "pymavlink", "torch")


def loaded_after(code: str) -> set[str]:
    """Top-level names of the modules a fresh interpreter holds after running ``code``."""
    script = (
        "import sys\n"
        f"{code}\n"
        "import json\n"
        "sys.stdout.write('\\n' + json.dumps(sorted(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120, check=True)
    return {name.split(".")[0] for name in json.loads(done.stdout.splitlines()[-1])}


def heavy(modules: set[str]) -> list[str]:
    return sorted(modules.intersection(HEAVY))


def test_import_package_loads_nothing_but_itself():
    modules = loaded_after("import rocsafe_dbn")
    outside = modules - set(sys.stdlib_module_names) - {"rocsafe_dbn"}
    # What the interpreter's own start-up (site, an editable install's finder) brings is
    # not the package's doing: compare with an empty program.
    outside -= loaded_after("pass")
    assert sorted(outside) == []


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["plan", "--help"],
                                  ["study", "--help"], ["serve", "--help"]])
def test_help_loads_no_numpy_and_nothing_heavy(argv):
    modules = loaded_after(
        "from rocsafe_dbn.cli.main import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass")
    assert "numpy" not in modules
    assert heavy(modules) == []


@pytest.mark.parametrize("module", ["rocsafe_dbn.simulation", "rocsafe_dbn.models",
                                    "rocsafe_dbn.inference", "rocsafe_dbn.sprt",
                                    "rocsafe_dbn.strategies"])
def test_the_search_stack_imports_only_numpy(module):
    # scipy (sparse matrices of a moving target, brentq of the operating characteristic),
    # networkx (naming a cycle) and numba (the compiled engine) load when first used.
    assert heavy(loaded_after(f"import {module}")) == []


def test_building_the_default_models_needs_no_scipy_or_networkx():
    modules = loaded_after(
        "from rocsafe_dbn.simulation import build_scenario, default_config, teams\n"
        "config = default_config()\n"
        "build_scenario(config).models_of(teams(config)[0])")
    assert heavy(modules) == []


def test_a_vectorised_block_runs_without_heavy_imports():
    # The compiled kernel loads numba; the vectorised loop (the reference) loads nothing heavy.
    modules = loaded_after(
        "from rocsafe_dbn.simulation import build_scenario, default_config, teams, run_block\n"
        "config = default_config()\n"
        "run_block(build_scenario(config), teams(config)[0], 0, 20, compiled=False)")
    assert heavy(modules) == []


def test_the_default_simulate_loads_only_the_scipy_numba_needs(tmp_path):
    # numba itself imports scipy and scipy.linalg (its BLAS check); a static search, the sweep
    # included, needs neither scipy's sparse matrices nor its kd-trees, and nothing of the survey.
    script = (
        "import json, sys\n"
        "from rocsafe_dbn.cli.main import main\n"
        "try:\n"
        f"    main(['simulate', '--runs', '4', '--no-plots', '--json', '--out', {str(tmp_path)!r}])\n"
        "except SystemExit:\n"
        "    pass\n"
        "sys.stdout.write('\\n' + json.dumps(sorted(sys.modules)))\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=300, check=True)
    modules = set(json.loads(done.stdout.splitlines()[-1]))
    assert "numba" in modules  # the search ran on the compiled kernel
    unneeded = ("scipy.sparse", "scipy.spatial", "scipy.optimize", "shapely", "pyproj",
                "matplotlib", "rocsafe_dbn.survey.routing.bounds", "rocsafe_dbn.survey.grid")
    assert sorted(m for m in modules if m.startswith(unneeded)) == []
