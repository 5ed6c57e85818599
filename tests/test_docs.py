"""The documentation site builds with warnings as errors: every page in the navigation exists,
every internal link and included file resolves, the API pages render from the docstrings, the
generated CLI and configuration references import, and every notebook executes. The built site
loads nothing from another host, its API reference shows cross-references rather than Sphinx
roles, and its diagram is drawn when the site is built."""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _docs_module(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "docs" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("docs") / "site"
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                           str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=900, env={**os.environ, "NO_MKDOCS_2_WARNING": "1",
                                            "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-4000:]
    return out


def test_the_documentation_builds_strictly(site):
    for page in ("index.html", "reference/cli/index.html", "reference/configuration/index.html",
                 "notebooks/declared_variants/index.html", "reference/api/index.html"):
        assert (site / page).is_file(), page
    cli = (site / "reference/cli/index.html").read_text()
    assert "rocsafe-dbn simulate" in cli and "rocsafe-dbn plan" in cli
    keys = (site / "reference/configuration/index.html").read_text()
    # The generated table lists keys of every section, e.g. the world's motion and the runs.
    assert "motion" in keys and "block_size" in keys


# Where fonts, scripts and data usually come from; not one may be named as an address anywhere
# in the site (``//host`` also catches protocol-relative addresses).
CDN_HOSTS = ("fonts.googleapis.com", "fonts.gstatic.com", "cdn.jsdelivr.net", "unpkg.com",
             "cdnjs.cloudflare.com", "api.github.com", "code.jquery.com", "ajax.googleapis.com",
             "use.fontawesome.com", "polyfill.io", "esm.sh", "cdn.skypack.dev")
# Attributes that make a browser fetch: every one must stay on the site (or be inline data).
LOADING = re.compile(r"<(?:script|img|iframe|source|audio|video|embed|track|input)\b[^>]*?\s"
                     r"(?:src|data|poster)\s*=\s*[\"']?([^\"'\s>]+)"
                     r"|<link\b[^>]*?\shref\s*=\s*[\"']?([^\"'\s>]+)"
                     r"|@import\s+(?:url\()?\s*[\"']?([^\"')\s;]+)"
                     r"|url\(\s*[\"']?([^\"')\s]+)"
                     r"|(?:import|fetch|importScripts)\(\s*[\"'`]([^\"'`]+)", re.I)
OUTSIDE = re.compile(r"^(?:[a-z][a-z0-9+.-]*:)?//", re.I)


def test_the_site_loads_nothing_from_another_host(site):
    files = [p for p in site.rglob("*") if p.suffix in (".html", ".js", ".css", ".map", ".mjs", ".svg")]
    assert len(files) > 20
    for path in files:
        text = path.read_text(encoding="utf-8", errors="replace")
        for host in CDN_HOSTS:
            assert f"//{host}" not in text, f"{path.relative_to(site)} names {host}"
        if path.suffix == ".map":
            continue  # a source map is read by developer tools only
        for match in LOADING.finditer(text):
            url = next(g for g in match.groups() if g is not None)
            # A <link rel="..."> to another host would be fetched too (stylesheet, preconnect,
            # icon); an <a href> is a link the reader follows, which is not checked.
            assert not OUTSIDE.match(url), f"{path.relative_to(site)} loads {url}"


def test_the_api_reference_renders_cross_references(site):
    api = (site / "reference/api/index.html").read_text()
    for role in (":meth:", ":class:", ":func:", ":mod:", ":attr:", ":data:"):
        assert role not in api, role
    # The roles became links to the objects on the page, e.g. TwoTBN.save's own anchor.
    links = re.findall(r'<a class="autorefs autorefs-internal"[^>]*href="([^"]+)"', api)
    assert len(links) > 50
    assert any(link.endswith("#rocsafe_dbn.models.network.TwoTBN") for link in links)


def test_the_world_model_diagram_is_drawn_when_the_site_is_built(site):
    page = (site / "concepts/world-model/index.html").read_text()
    assert "flowchart LR" not in page and 'class="mermaid"' not in page
    start = page.index('<div class="diagram"><svg')
    svg = page[start:page.index("</svg>", start)]
    # The Markdown's diagram has 8 nodes and 7 edges (counted in docs/concepts/world-model.md).
    assert svg.count('marker-end="url(#arrow)"') == 7
    for label in ("TargetLoc", "AgentLoc", "SearchStatus", "Action", "SensorReading"):
        assert f">{label}</text>" in svg


def test_a_diagram_outside_the_drawn_subset_is_refused():
    diagrams = _docs_module("diagrams")
    chart = diagrams.parse("flowchart LR\n  subgraph s [one]\n    A[a]\n    B[b]:::x\n  end\n"
                           "  A --> B\n  classDef x fill:#ffe9b3\n")
    assert chart.edges == [("A", "B")] and chart.fills == {"x": "#ffe9b3"}
    with pytest.raises(ValueError, match="A -.-> B"):
        diagrams.parse("flowchart LR\n  A[a]\n  B[b]\n  A -.-> B\n")
    with pytest.raises(ValueError, match="'C'"):
        diagrams.parse("flowchart LR\n  A[a]\n  A --> C\n")


def test_sphinx_roles_become_cross_references():
    griffe = pytest.importorskip("griffe")
    roles = _docs_module("sphinx_roles")
    module = griffe.Module("pkg")
    cls = griffe.Class("Model", parent=module)
    module.set_member("Model", cls)
    method = griffe.Function("save", parent=cls)
    cls.set_member("save", method)
    text = roles.rewrite("See :meth:`~Model.save` and :class:`Model`, :func:`missing`.", method)
    assert text == ('See <autoref identifier="pkg.Model.save" optional><code>save</code></autoref>'
                    ' and <autoref identifier="pkg.Model" optional><code>Model</code></autoref>, '
                    "<code>missing</code>.")
