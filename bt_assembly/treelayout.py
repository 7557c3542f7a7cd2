"""A pure-Python top-down layout of a behaviour tree, and SVG/PNG drawings of it.

``bt-assembly render`` uses it when Graphviz's ``dot`` program is absent (or with
``--engine python``), and the browser monitor (:mod:`bt_assembly.monitor`) draws the same
layout. A behaviour tree is a tree, so no general graph layout is needed: one row per depth,
children left to right in their order, each subtree packed against its left sibling as close
as their rows allow, and a parent centred over its first and last child.

Nodes keep py_trees' ``dot_tree`` look: the shape and fill per node class (selector: cyan
octagon, sequence: orange box, parallel: gold parallelogram, decorator: ghost-white ellipse,
behaviour: grey ellipse), the memory/synchronise symbols before composite names, and the
node names themselves, which carry the guards' annotations (``Align.pre``, ``Align.post``,
``Align.inv[healthy, grasped, ...]``).

Units are points (1/72 inch) at the label font size :data:`FONT_SIZE`; ``x``/``y`` are node
centres, ``y`` grows downwards.
"""

from __future__ import annotations

import html
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

FONT_SIZE = 9.0
LINE_HEIGHT = 11.0
H_GAP = 10.0
V_GAP = 34.0
MARGIN = 8.0
FONT_FAMILY = "Helvetica, Arial, sans-serif"

# py_trees.display.dot_tree's (shape, fill, font colour) per display kind (ticklog.display_kind).
KIND_STYLE = {
    "selector_with_memory": ("octagon", "cyan", "black"),
    "selector_without_memory": ("octagon", "cyan", "black"),
    "sequence_with_memory": ("box", "orange", "black"),
    "sequence_without_memory": ("box", "orange", "black"),
    "parallel": ("parallelogram", "gold", "black"),
    "decorator": ("ellipse", "ghostwhite", "black"),
    "behaviour": ("ellipse", "gray", "black"),
}
MEMORY_SYMBOL = "\u24c2"  # py_trees' unicode "memory" symbol (circled M)

# Advance widths of Helvetica in em, for estimating label widths without a font renderer.
_NARROW = set("ijlI.,:;'|![]()`") | {" "}
_SEMI = set("frt-/\\\"*")
_WIDE = set("mwMW@%")
_UPPER_WIDE = set("ABCDGHKNOQRUVXY&")


def text_width(text: str, size: float = FONT_SIZE) -> float:
    """Estimated width of ``text`` in points at font ``size`` (Helvetica metrics)."""
    w = 0.0
    for ch in text:
        if ch in _NARROW:
            w += 0.28
        elif ch in _SEMI:
            w += 0.36
        elif ch in _WIDE:
            w += 0.86
        elif ch in _UPPER_WIDE:
            w += 0.70
        elif ch.isupper():
            w += 0.66
        elif ord(ch) > 0x2000:  # symbols such as the memory mark
            w += 0.9
        else:
            w += 0.56
    return w * size


@dataclass
class LayoutNode:
    """One drawn node: ``key`` identifies it (a tick-log path or a dot node name)."""

    key: str
    label: str
    shape: str = "ellipse"
    fill: str = "gray"
    font_colour: str = "black"
    kind: str = "behaviour"
    children: list[LayoutNode] = field(default_factory=list)
    x: float = 0.0
    y: float = 0.0
    w: float = 0.0
    h: float = 0.0
    depth: int = 0

    def walk(self) -> Iterator[LayoutNode]:
        """This node and its descendants, parents first (depth-first, in child order)."""
        yield self
        for c in self.children:
            yield from c.walk()


@dataclass
class Layout:
    """A laid-out tree: ``root`` with positions filled in, and the drawing's size [pt]."""

    root: LayoutNode
    width: float
    height: float

    @property
    def nodes(self) -> list[LayoutNode]:
        """Every node, parents first in child order (:meth:`LayoutNode.walk`)."""
        return list(self.root.walk())

    def edges(self) -> list[tuple[LayoutNode, LayoutNode]]:
        """``(parent, child)`` for every edge, in :attr:`nodes` order."""
        return [(n, c) for n in self.root.walk() for c in n.children]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for the browser page: nodes in :meth:`nodes` order with their parent's
        index (-1 for the root)."""
        index = {id(n): i for i, n in enumerate(self.root.walk())}
        out = []
        parents = {id(c): index[id(n)] for n in self.root.walk() for c in n.children}
        for n in self.root.walk():
            out.append({"key": n.key, "label": n.label, "shape": n.shape,
                        "fill": css_colour(n.fill), "kind": n.kind,
                        "x": round(n.x, 1), "y": round(n.y, 1),
                        "w": round(n.w, 1), "h": round(n.h, 1),
                        "parent": parents.get(id(n), -1), "leaf": not n.children})
        return {"width": round(self.width, 1), "height": round(self.height, 1), "nodes": out}


def _size(node: LayoutNode) -> tuple[float, float]:
    lines = node.label.split("\n")
    tw = max(text_width(s) for s in lines)
    th = LINE_HEIGHT * len(lines)
    if node.shape == "ellipse":
        return tw * 1.18 + 14.0, th + 12.0
    if node.shape == "octagon":
        return tw + 22.0, th + 10.0
    if node.shape == "parallelogram":
        return tw + 26.0, th + 10.0
    return tw + 14.0, th + 10.0


def layout(root: LayoutNode) -> Layout:
    """Sizes and places every node under ``root`` (in place) and returns the :class:`Layout`.

    Subtrees are packed by their contours (Reingold-Tilford without threads): each row of a
    subtree has a left and right extent, and a child is placed as close to its left sibling as
    the rows they share allow (:data:`H_GAP` apart), so a narrow subtree next to a wide, deep
    one does not get the deep one's width."""
    for n in root.walk():
        n.w, n.h = _size(n)
    depth_h: dict[int, float] = {}
    rel: dict[int, float] = {}  # x of each node relative to its parent

    def contour(n: LayoutNode, depth: int) -> dict[int, tuple[float, float]]:
        """Per row, the extent of ``n``'s subtree relative to ``n``'s centre."""
        n.depth = depth
        depth_h[depth] = max(depth_h.get(depth, 0.0), n.h)
        own = {depth: (-n.w / 2.0, n.w / 2.0)}
        if not n.children:
            return own
        acc: dict[int, tuple[float, float]] = {}
        offsets: list[float] = []
        for c in n.children:
            cc = contour(c, depth + 1)
            shift = 0.0
            if acc:
                shift = max(acc[d][1] + H_GAP - cc[d][0] for d in cc if d in acc)
            offsets.append(shift)
            for d, (lo, hi) in cc.items():
                if d in acc:
                    acc[d] = (min(acc[d][0], lo + shift), max(acc[d][1], hi + shift))
                else:
                    acc[d] = (lo + shift, hi + shift)
        mid = (offsets[0] + offsets[-1]) / 2.0
        for c, off in zip(n.children, offsets, strict=True):
            rel[id(c)] = off - mid
        own.update({d: (lo - mid, hi - mid) for d, (lo, hi) in acc.items()})
        return own

    extent = contour(root, 0)
    left = min(lo for lo, _ in extent.values())
    right = max(hi for _, hi in extent.values())
    tops = {}
    y = MARGIN
    for d in sorted(depth_h):
        tops[d] = y
        y += depth_h[d] + V_GAP

    def place(n: LayoutNode, x: float) -> None:
        n.x = x
        n.y = tops[n.depth] + depth_h[n.depth] / 2.0
        for c in n.children:
            place(c, x + rel[id(c)])

    place(root, MARGIN - left)
    return Layout(root, right - left + 2 * MARGIN, y - V_GAP + MARGIN)


# -- building the node tree --------------------------------------------------------------------
def from_structure(tree: Mapping[str, Any]) -> LayoutNode:
    """Nodes from a tick log header's tree (``{name, type, kind, path, children}``, see
    :func:`bt_assembly.skills.ticklog.tree_structure`); keys are the node paths."""
    kind = str(tree.get("kind", "behaviour"))
    shape, fill, font = KIND_STYLE.get(kind, KIND_STYLE["behaviour"])
    name = str(tree.get("name", "?"))
    label = f"{MEMORY_SYMBOL} {name}" if kind.endswith("_with_memory") else name
    kids = tree.get("children") or []
    return LayoutNode(key=str(tree.get("path", name)), label=label, shape=shape, fill=fill,
                      font_colour=font, kind=kind,
                      children=[from_structure(c) for c in kids if isinstance(c, Mapping)])


def _unquote(value: Any) -> str:
    s = "" if value is None else str(value)
    if len(s) >= 2 and s[0] == s[-1] == '"':
        s = s[1:-1].replace('\\"', '"')
    return s.replace("\\n", "\n")


def from_dot(graph: Any) -> LayoutNode:
    """Nodes from a pydot graph made by ``py_trees.display.dot_tree`` (labels, shapes and
    colours as that graph has them; child order is the edge order, as ``ordering=out``)."""
    nodes: dict[str, Any] = {}
    for n in graph.get_nodes():
        name = _unquote(n.get_name())
        if name in ("node", "edge", "graph"):
            continue
        nodes[name] = n
    children: dict[str, list[str]] = {k: [] for k in nodes}
    has_parent: set[str] = set()
    for e in graph.get_edges():
        src, dst = _unquote(e.get_source()), _unquote(e.get_destination())
        if src in nodes and dst in nodes:
            children[src].append(dst)
            has_parent.add(dst)
    roots = [k for k in nodes if k not in has_parent]
    if len(roots) != 1:
        raise ValueError(f"expected a tree with one root, got {len(roots)} roots")

    def build(name: str) -> LayoutNode:
        n = nodes[name]
        attrs = n.get_attributes()
        label = _unquote(attrs.get("label", name))
        shape = _unquote(attrs.get("shape", "ellipse"))
        kind = {"octagon": "selector", "box": "sequence", "parallelogram": "parallel"}.get(
            shape, "behaviour")
        return LayoutNode(key=name, label=label, shape=shape,
                          fill=_unquote(attrs.get("fillcolor", "gray")),
                          font_colour=_unquote(attrs.get("fontcolor", "black")), kind=kind,
                          children=[build(c) for c in children[name]])

    return build(roots[0])


# -- drawing --------------------------------------------------------------------------------
def css_colour(name: str) -> str:
    """A Graphviz/X11 colour name as CSS understands it (``grayNN`` becomes hex)."""
    low = name.lower()
    for prefix in ("gray", "grey"):
        if low.startswith(prefix) and low[len(prefix):].isdigit():
            v = round(int(low[len(prefix):]) * 255 / 100)
            return f"#{v:02x}{v:02x}{v:02x}"
    return name


def outline(n: LayoutNode) -> list[tuple[float, float]]:
    """The polygon of a box, octagon or parallelogram node (clockwise from the top left)."""
    x0, x1, y0, y1 = n.x - n.w / 2, n.x + n.w / 2, n.y - n.h / 2, n.y + n.h / 2
    if n.shape == "octagon":
        c = min(n.h * 0.3, n.w * 0.2)
        return [(x0 + c, y0), (x1 - c, y0), (x1, y0 + c), (x1, y1 - c), (x1 - c, y1),
                (x0 + c, y1), (x0, y1 - c), (x0, y0 + c)]
    if n.shape == "parallelogram":
        s = n.h * 0.45
        return [(x0 + s, y0), (x1, y0), (x1 - s, y1), (x0, y1)]
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def edge_path(parent: LayoutNode, child: LayoutNode) -> tuple[tuple[float, float], ...]:
    """Cubic Bezier control points (start, c1, c2, end) from the parent's bottom to the
    child's top."""
    sx, sy = parent.x, parent.y + parent.h / 2
    ex, ey = child.x, child.y - child.h / 2
    my = (sy + ey) / 2
    return (sx, sy), (sx, my), (ex, my), (ex, ey)


def to_svg(lay: Layout) -> str:
    """The layout as a standalone SVG document."""
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{lay.width:.0f}pt" '
           f'height="{lay.height:.0f}pt" viewBox="0 0 {lay.width:.1f} {lay.height:.1f}">',
           '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" '
           'markerHeight="7" orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z"/>'
           '</marker></defs>',
           f'<g font-family="{FONT_FAMILY}" font-size="{FONT_SIZE:g}">']
    for p, c in lay.edges():
        (sx, sy), (ax, ay), (bx, by), (ex, ey) = edge_path(p, c)
        out.append(f'<path d="M{sx:.1f},{sy:.1f} C{ax:.1f},{ay:.1f} {bx:.1f},{by:.1f} '
                   f'{ex:.1f},{ey:.1f}" fill="none" stroke="black" marker-end="url(#arrow)"/>')
    for n in lay.root.walk():
        fill = css_colour(n.fill)
        title = f"<title>{html.escape(n.label)}</title>"
        if n.shape == "ellipse":
            shape = (f'<ellipse cx="{n.x:.1f}" cy="{n.y:.1f}" rx="{n.w / 2:.1f}" '
                     f'ry="{n.h / 2:.1f}" fill="{fill}" stroke="black"/>')
        else:
            pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in outline(n))
            shape = f'<polygon points="{pts}" fill="{fill}" stroke="black"/>'
        lines = n.label.split("\n")
        y0 = n.y - LINE_HEIGHT * (len(lines) - 1) / 2 + FONT_SIZE * 0.35
        text = "".join(f'<tspan x="{n.x:.1f}" y="{y0 + i * LINE_HEIGHT:.1f}">'
                       f"{html.escape(s)}</tspan>" for i, s in enumerate(lines))
        out.append(f'<g class="node">{title}{shape}<text text-anchor="middle" '
                   f'fill="{css_colour(n.font_colour)}">{text}</text></g>')
    out.append("</g></svg>")
    return "\n".join(out) + "\n"


def write_png(lay: Layout, path: str | os.PathLike[str], dpi: float = 144.0) -> None:
    """Draws the layout with matplotlib (Agg) into a PNG file (written atomically)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Ellipse, FancyArrowPatch, Polygon
    from matplotlib.path import Path as MPath

    fig = Figure(figsize=(lay.width / 72.0, lay.height / 72.0), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, lay.width)
    ax.set_ylim(lay.height, 0)
    ax.axis("off")
    for p, c in lay.edges():
        verts = list(edge_path(p, c))
        curve = MPath(verts, [MPath.MOVETO, MPath.CURVE4, MPath.CURVE4, MPath.CURVE4])
        ax.add_patch(FancyArrowPatch(path=curve, arrowstyle="-|>", mutation_scale=8,
                                     linewidth=0.8, color="black"))
    for n in lay.root.walk():
        fill = css_colour(n.fill)
        if n.shape == "ellipse":
            ax.add_patch(Ellipse((n.x, n.y), n.w, n.h, facecolor=fill, edgecolor="black",
                                 linewidth=0.8))
        else:
            ax.add_patch(Polygon(outline(n), closed=True, facecolor=fill, edgecolor="black",
                                 linewidth=0.8))
        ax.text(n.x, n.y, n.label, ha="center", va="center", fontsize=FONT_SIZE,
                color=css_colour(n.font_colour), linespacing=1.1,
                fontfamily=["DejaVu Sans", "STIXGeneral"])
    from bt_assembly.atomic import atomic_write

    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
