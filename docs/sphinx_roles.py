"""A griffe extension for the API pages: the docstrings' Sphinx roles (``:class:`Limits```,
``:meth:`~TwoTBN.save```) become mkdocstrings cross-references, links where the target is on
the site and code where it is not, so no page shows a raw ``:meth:``.

The role's target is resolved the way Sphinx would, from the docstring's own object outwards
(its members, then its parents' members and imports); ``~`` shows the last name only.
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:meth|class|func|mod|attr|data|obj|exc|const):`(~?)([^`<]+?)`")


def resolve(obj: griffe.Object, name: str) -> str | None:
    """The full path of ``name`` (dotted, as written in ``obj``'s docstring), or ``None``."""
    head, _, rest = name.lstrip(".").partition(".")
    for scope in (obj, *_parents(obj)):
        try:
            path = scope.resolve(head)
        except (griffe.NameResolutionError, AttributeError):
            continue
        return f"{path}.{rest}" if rest else path
    return name if "." in name else None  # already a full path, e.g. rocsafe_dbn.models.Grid


def _parents(obj: griffe.Object):
    parent = obj.parent
    while parent is not None:
        yield parent
        parent = parent.parent


def rewrite(text: str, obj: griffe.Object) -> str:
    """``text`` with every Sphinx role replaced by an optional autorefs cross-reference."""
    def replace(match: re.Match) -> str:
        tilde, name = match[1], match[2].strip()
        shown = html.escape(name.rsplit(".", 1)[-1] if tilde else name)
        path = resolve(obj, name)
        if path is None:
            return f"<code>{shown}</code>"
        # ``optional``: a target not rendered on the site gives code, not a broken link.
        return f'<autoref identifier="{html.escape(path)}" optional><code>{shown}</code></autoref>'

    return _ROLE.sub(replace, text)


class SphinxRoles(griffe.Extension):
    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for obj in _walk(pkg):
            if obj.docstring is not None:
                obj.docstring.value = rewrite(obj.docstring.value, obj)


def _walk(obj: griffe.Object):
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member)  # type: ignore[arg-type]
