"""Mermaid flowcharts drawn as SVG when the site is built, so that a page needs no diagram
library from the internet (GitHub still renders the same fenced block from the Markdown).

Only the subset the pages use is read; anything else is an error naming the line, so a
diagram is never drawn wrong in silence::

    flowchart LR
      subgraph ID [label]        (one column of the drawing; ``end`` closes it)
        NODE[label]              (optionally ``NODE[label]:::class``)
      end
      A --> B
      classDef class fill:#rrggbb

Layout: each subgraph is a column, left to right; the tallest column keeps its nodes in the
order they are declared and every other node sits level with the mean row of the nodes it is
joined to. Edges between columns are straight arrows; edges inside a column bend out to its
right, wider the more rows they span.
"""

from __future__ import annotations

import html
import re
from dataclasses import dataclass, field

_SUBGRAPH = re.compile(r"subgraph\s+(\S+)\s*\[([^\]]+)\]$")
_NODE = re.compile(r"(\w+)\[([^\]]+)\](?::::(\w+))?$")
_EDGE = re.compile(r"(\w+)\s*-->\s*(\w+)$")
_CLASSDEF = re.compile(r"classDef\s+(\w+)\s+fill:(#[0-9a-fA-F]{3,6})$")

ROW = 56          # pixels between rows
NODE_HEIGHT = 34
CHAR = 8.2        # width of one character of the label at 14 px, a generous estimate
COLUMN_GAP = 90   # between the columns' boxes
PAD = 14          # inside a subgraph's box


@dataclass
class Column:
    label: str
    nodes: list[str] = field(default_factory=list)


@dataclass
class Flowchart:
    columns: list[Column]
    labels: dict[str, str]
    classes: dict[str, str]
    fills: dict[str, str]
    edges: list[tuple[str, str]]


def parse(source: str) -> Flowchart:
    """The flowchart in ``source`` (mermaid text); ``ValueError`` naming a line outside the subset."""
    lines = [line.strip() for line in source.strip().splitlines() if line.strip()]
    if not lines or lines[0] != "flowchart LR":
        raise ValueError(f"mermaid: only 'flowchart LR' diagrams are drawn, got {lines[:1]}")
    columns: list[Column] = []
    labels: dict[str, str] = {}
    classes: dict[str, str] = {}
    fills: dict[str, str] = {}
    edges: list[tuple[str, str]] = []
    current: Column | None = None
    for line in lines[1:]:
        if m := _SUBGRAPH.match(line):
            current = Column(m[2])
            columns.append(current)
        elif line == "end":
            current = None
        elif m := _NODE.match(line):
            labels[m[1]] = m[2]
            if m[3]:
                classes[m[1]] = m[3]
            if current is None:
                current = Column("")
                columns.append(current)
            current.nodes.append(m[1])
        elif m := _EDGE.match(line):
            edges.append((m[1], m[2]))
        elif m := _CLASSDEF.match(line):
            fills[m[1]] = m[2]
        else:
            raise ValueError(f"mermaid: cannot draw the line {line!r} (see docs/diagrams.py)")
    for a, b in edges:
        for name in (a, b):
            if name not in labels:
                raise ValueError(f"mermaid: the edge {a} --> {b} names the undeclared node {name!r}")
    return Flowchart(columns, labels, classes, fills, edges)


def _rows(chart: Flowchart) -> dict[str, float]:
    """Each node's row: the tallest column in order, the others level with their neighbours."""
    tallest = max(chart.columns, key=lambda c: len(c.nodes))
    row = {name: float(i) for i, name in enumerate(tallest.nodes)}
    for column in chart.columns:
        if column is tallest:
            continue
        wanted = []
        for i, name in enumerate(column.nodes):
            near = [row[b] for a, b in chart.edges if a == name and b in row]
            near += [row[a] for a, b in chart.edges if b == name and a in row]
            wanted.append((sum(near) / len(near) if near else float(i), i, name))
        taken: set[float] = set()
        for target, _, name in sorted(wanted):
            slot = float(round(target))
            while slot in taken:
                slot += 1.0
            taken.add(slot)
            row[name] = slot
    return row


def render(source: str) -> str:
    """``source`` (mermaid text) as an inline ``<svg>`` element coloured by the page's theme."""
    chart = parse(source)
    row = _rows(chart)
    width = {name: CHAR * len(label) + 24 for name, label in chart.labels.items()}
    column_of = {name: k for k, c in enumerate(chart.columns) for name in c.nodes}
    column_width = [max(width[n] for n in c.nodes) + 2 * PAD for c in chart.columns]
    # Room on the right of a column for the arcs of its inner edges.
    bulge = [max([abs(row[b] - row[a]) * 20 + 10 for a, b in chart.edges
                  if column_of[a] == column_of[b] == k] or [0.0]) for k in range(len(chart.columns))]
    left, x = [], 10.0
    for k in range(len(chart.columns)):
        left.append(x)
        x += column_width[k] + bulge[k] + COLUMN_GAP
    total_width = x - COLUMN_GAP + 10
    top = 34.0  # below the column titles
    n_rows = max(row.values()) + 1
    height = top + n_rows * ROW + 10
    centre = {n: (left[column_of[n]] + column_width[column_of[n]] / 2, top + PAD + row[n] * ROW
                  + NODE_HEIGHT / 2) for n in chart.labels}
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {total_width:.0f} {height:.0f}" '
           f'width="{total_width:.0f}" role="img" class="diagram" '
           f'style="max-width:100%;height:auto;font-size:14px;font-family:inherit">',
           '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" '
           'markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" '
           'fill="currentColor"/></marker></defs>']
    for k, column in enumerate(chart.columns):
        rows = [row[n] for n in column.nodes]
        y0 = top + min(rows) * ROW
        h = (max(rows) - min(rows)) * ROW + NODE_HEIGHT + 2 * PAD
        if column.label:
            out.append(f'<rect x="{left[k]:.1f}" y="{y0:.1f}" width="{column_width[k] + bulge[k]:.1f}" '
                       f'height="{h:.1f}" rx="6" fill="none" stroke="currentColor" '
                       f'stroke-opacity="0.35" stroke-dasharray="4 3"/>')
            out.append(f'<text x="{left[k] + 4:.1f}" y="{y0 - 8:.1f}" fill="currentColor">'
                       f'{html.escape(column.label)}</text>')
    for a, b in chart.edges:
        (xa, ya), (xb, yb) = centre[a], centre[b]
        if column_of[a] == column_of[b]:  # an arc out to the column's right
            x_out = left[column_of[a]] + column_width[column_of[a]] - PAD
            sa, sb = xa + width[a] / 2, xb + width[b] / 2
            reach = x_out + abs(row[b] - row[a]) * 20
            path = f"M{sa:.1f},{ya:.1f} C{reach:.1f},{ya:.1f} {reach:.1f},{yb:.1f} {sb:.1f},{yb:.1f}"
        else:
            sa, sb = (xa + width[a] / 2, xb - width[b] / 2) if xb > xa else (xa - width[a] / 2, xb + width[b] / 2)
            path = f"M{sa:.1f},{ya:.1f} L{sb:.1f},{yb:.1f}"
        out.append(f'<path d="{path}" fill="none" stroke="currentColor" stroke-width="1.4" '
                   f'marker-end="url(#arrow)"/>')
    for name, label in chart.labels.items():
        cx, cy = centre[name]
        fill = chart.fills.get(chart.classes.get(name, ""))
        style = (f'fill="{fill}" stroke="currentColor"' if fill else
                 'fill="var(--md-default-bg-color, #fff)" stroke="currentColor"')
        text_fill = "#000" if fill else "currentColor"  # dark text on a light fill, in both themes
        out.append(f'<rect x="{cx - width[name] / 2:.1f}" y="{cy - NODE_HEIGHT / 2:.1f}" '
                   f'width="{width[name]:.1f}" height="{NODE_HEIGHT}" rx="5" {style}/>')
        out.append(f'<text x="{cx:.1f}" y="{cy + 5:.1f}" text-anchor="middle" fill="{text_fill}">'
                   f'{html.escape(label)}</text>')
    out.append("</svg>")
    return "".join(out)
