"""The documentation site builds with warnings as errors: every page in the navigation exists,
every internal link and included file resolves, the API pages render from the docstrings, the
generated CLI and configuration references import, and every notebook executes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_documentation_builds_strictly(tmp_path):
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(tmp_path / "site")], cwd=ROOT, capture_output=True, text=True,
                          timeout=900, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1",
                                            "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-4000:]
    site = tmp_path / "site"
    for page in ("index.html", "reference/cli/index.html", "reference/configuration/index.html",
                 "notebooks/declared_variants/index.html", "reference/api/index.html"):
        assert (site / page).is_file(), page
    cli = (site / "reference/cli/index.html").read_text()
    assert "rocsafe-dbn simulate" in cli and "rocsafe-dbn plan" in cli
    keys = (site / "reference/configuration/index.html").read_text()
    # The generated table lists keys of every section, e.g. the world's motion and the runs.
    assert "motion" in keys and "block_size" in keys
