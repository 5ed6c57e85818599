"""mkdocs hooks: reference pages generated from the code, so they cannot fall out of date, and
a site that loads nothing from another host.

- ``<!-- cli-help -->`` becomes the ``--help`` text of ``rocsafe-dbn`` and of every subcommand;
- ``<!-- config-keys -->`` becomes a table of every configuration section and key of
  ``rocsafe-dbn simulate`` (name, type, default), read from the configuration's dataclasses;
- a ```` ```mermaid ```` block becomes an inline SVG drawn now (``docs/diagrams.py``), not by
  a script from a CDN in the reader's browser;
- the notebook pages lose nbconvert's loader of mermaid from a CDN (no notebook draws one), and
  the theme's script loses the addresses it would fetch from other hosts on paths this site
  never takes (the GitHub API for a ``repo_url`` on GitHub, mermaid and a ResizeObserver
  polyfill from unpkg), so that not even a surprise can reach the internet.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum
import importlib.util
import re
import sys
from pathlib import Path

# Hosts a documentation site typically fetches fonts, scripts or data from; none may remain in
# the built site (tests/test_docs.py greps for them).
OUTSIDE_HOSTS = ("fonts.googleapis.com", "fonts.gstatic.com", "cdn.jsdelivr.net", "unpkg.com",
                 "cdnjs.cloudflare.com", "api.github.com")
_OUTSIDE_URL = re.compile(r"https?://(?:" + "|".join(re.escape(h) for h in OUTSIDE_HOSTS)
                          + r")/[^\s\"'`)]*")
_MERMAID_BLOCK = re.compile(r"^```mermaid\n(.*?)^```[ \t]*$", re.S | re.M)
# nbconvert's lab template: a module script that imports mermaid from cdnjs for the notebook's
# mermaid outputs.
_NBCONVERT_MERMAID = re.compile(r'<script type="module">\s*document\.addEventListener\('
                                r'"DOMContentLoaded".*?jp-Mermaid.*?</script>', re.S)


def _diagrams():
    spec = importlib.util.spec_from_file_location("diagrams", Path(__file__).with_name("diagrams.py"))
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules["diagrams"] = module  # its dataclasses look themselves up there
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def _cli_help() -> str:
    from rocsafe_dbn.cli.main import build_parser

    parser = build_parser()
    parts = ["```text\n$ rocsafe-dbn --help\n" + parser.format_help() + "```"]
    for action in parser._actions:  # argparse keeps the subcommands here
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                parts.append(f"## `rocsafe-dbn {name}`\n\n```text\n$ rocsafe-dbn {name} --help\n"
                             f"{sub.format_help()}```")
    return "\n\n".join(parts)


def _default(field: dataclasses.Field) -> str:
    if field.default is not dataclasses.MISSING:
        value = field.default
    elif field.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        value = field.default_factory()  # type: ignore[misc]
    else:
        return ""
    if isinstance(value, enum.Enum):
        return f'`"{value.value}"`'
    if isinstance(value, tuple) and value and isinstance(value[0], enum.Enum):
        return "`[" + ", ".join(f'"{v.value}"' for v in value) + "]`"
    return "(unset)" if value is None else f"`{value}`"


def _config_keys() -> str:
    from rocsafe_dbn.simulation.config import SECTIONS, AgentConfig

    rows = ["| section | key | type | default |", "| --- | --- | --- | --- |"]
    for section, cls in [*SECTIONS.items(), ("[agent]] (each)", AgentConfig)]:
        for field in dataclasses.fields(cls):
            kind = str(field.type).replace("|", "or")
            rows.append(f"| `[{section}]` | `{field.name}` | {kind} | {_default(field)} |")
    from rocsafe_dbn.spec.experiment import SearchDrone

    for name, info in SearchDrone.model_fields.items():  # a pydantic model, not a dataclass
        kind = getattr(info.annotation, "__name__", str(info.annotation))
        value = "(unset)" if info.default is None else f"`{info.default}`"
        rows.append(f"| `[[drone]]` (each) | `{name}` | {kind} | {value} |")
    return "\n".join(rows)


def on_page_markdown(markdown: str, **kwargs: object) -> str:
    if "<!-- cli-help -->" in markdown:
        markdown = markdown.replace("<!-- cli-help -->", _cli_help())
    if "<!-- config-keys -->" in markdown:
        markdown = markdown.replace("<!-- config-keys -->", _config_keys())
    if "```mermaid" in markdown:
        render = _diagrams().render
        markdown = _MERMAID_BLOCK.sub(lambda m: f'<div class="diagram">{render(m[1])}</div>', markdown)
    return markdown


def on_post_page(output: str, page, **kwargs: object) -> str:
    if 'class="jp-Mermaid' in output:
        raise ValueError(f"{page.file.src_path}: a notebook's mermaid output needs mermaid from a "
                         "CDN; draw the diagram another way")
    return _NBCONVERT_MERMAID.sub("", output)


def on_post_build(config, **kwargs: object) -> None:
    # The theme's bundle (and its source map) as copied into the site, not the installed theme.
    for path in Path(config["site_dir"], "assets", "javascripts").glob("*.js*"):
        text = path.read_text(encoding="utf-8")
        cleaned = _OUTSIDE_URL.sub("", text)
        if cleaned != text:
            path.write_text(cleaned, encoding="utf-8")
