"""mkdocs hooks: reference pages generated from the code, so they cannot fall out of date.

- ``<!-- cli-help -->`` becomes the ``--help`` text of ``rocsafe-dbn`` and of every subcommand;
- ``<!-- config-keys -->`` becomes a table of every configuration section and key of
  ``rocsafe-dbn simulate`` (name, type, default), read from the configuration's dataclasses.
"""

from __future__ import annotations

import argparse
import dataclasses
import enum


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
    return "\n".join(rows)


def on_page_markdown(markdown: str, **kwargs: object) -> str:
    if "<!-- cli-help -->" in markdown:
        markdown = markdown.replace("<!-- cli-help -->", _cli_help())
    if "<!-- config-keys -->" in markdown:
        markdown = markdown.replace("<!-- config-keys -->", _config_keys())
    return markdown
