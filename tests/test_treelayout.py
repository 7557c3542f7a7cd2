"""The pure-Python tree layout and `render -o svg|png` without Graphviz's `dot`."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import py_trees
import pytest

from bt_assembly import treelayout
from bt_assembly.paths import resource
from bt_assembly.skills.loader import load_tree
from bt_assembly.skills.ticklog import tree_structure

ASSEMBLY = str(resource("trees", "assembly.yaml"))


def _overlap(a: treelayout.LayoutNode, b: treelayout.LayoutNode) -> bool:
    return (abs(a.x - b.x) < (a.w + b.w) / 2 - 1e-6) and (abs(a.y - b.y) < (a.h + b.h) / 2 - 1e-6)


@pytest.mark.parametrize("tree_file", ["assembly.yaml", "recovery.yaml"])
def test_layout_is_a_top_down_tree_without_overlaps(tree_file: str) -> None:
    root = load_tree(resource("trees", tree_file)).root
    lay = treelayout.layout(treelayout.from_dot(py_trees.display.dot_tree(root)))
    nodes = lay.nodes
    assert len(nodes) == len(list(root.iterate()))
    for i, a in enumerate(nodes):
        assert a.w > treelayout.text_width(a.label.split("\n")[0]) > 0
        assert 0 <= a.x - a.w / 2 and a.x + a.w / 2 <= lay.width + 1e-6
        for b in nodes[i + 1:]:
            assert not _overlap(a, b), (a.label, b.label)
    for parent, child in lay.edges():
        assert child.y > parent.y  # children below their parent
    for n in nodes:
        xs = [c.x for c in n.children]
        assert xs == sorted(xs)  # children left to right in their order
        if n.children and n.w <= n.children[-1].x - n.children[0].x + n.children[-1].w:
            assert n.children[0].x - 1e-6 <= n.x <= n.children[-1].x + 1e-6


def test_labels_keep_symbols_guards_and_dot_styles() -> None:
    root = load_tree(ASSEMBLY).root
    graph = py_trees.display.dot_tree(root)
    lay = treelayout.layout(treelayout.from_dot(graph))
    by_label = {n.label.replace(treelayout.MEMORY_SYMBOL, "M").strip(): n for n in lay.nodes}
    assert any(lab.startswith("Align.inv[healthy") for lab in by_label)
    assert {"Align.post", "Align.pre", "Insert.post"} <= set(by_label)
    # the memory mark of a memory sequence, as dot_tree writes it
    assert any(n.label.startswith(("\u24c2", "M ")) and n.shape == "box" for n in lay.nodes)
    assert by_label["Align"].shape == "octagon" and by_label["Align"].fill == "cyan"
    # the log header's structure gives the same nodes, shapes and colours as the dot graph
    again = treelayout.layout(treelayout.from_structure(tree_structure(root)))

    def plain(n: treelayout.LayoutNode) -> tuple[str, str, str]:
        name = n.label.replace(treelayout.MEMORY_SYMBOL, "").lstrip("M ").strip()
        return name.rstrip("*"), n.shape, n.fill

    assert [plain(n) for n in again.nodes] == [plain(n) for n in lay.nodes]


def _render_without_dot(tmp_path, out: str, *extra: str) -> subprocess.CompletedProcess[str]:
    """`bt-assembly render` in a fresh interpreter whose PATH holds no `dot`."""
    empty = tmp_path / "bin"
    empty.mkdir(exist_ok=True)
    env = dict(os.environ, PATH=str(empty), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "bt_assembly.cli", "render", ASSEMBLY, "-o", out,
                           *extra], capture_output=True, text=True, env=env, timeout=120)


def test_render_svg_and_png_without_graphviz(tmp_path) -> None:
    svg = tmp_path / "tree.svg"
    proc = _render_without_dot(tmp_path, str(svg))
    assert proc.returncode == 0, proc.stderr
    text = svg.read_text()
    n_nodes = len(list(load_tree(ASSEMBLY).root.iterate()))
    assert text.count('<g class="node">') == n_nodes
    assert text.count("marker-end=") == n_nodes - 1  # one edge per non-root node
    assert "Align.inv[healthy, grasped" in text and "ProbeTilt" in text
    assert 'fill="cyan"' in text and 'fill="orange"' in text and "<ellipse" in text
    assert "graphviz" not in text.lower()
    png = tmp_path / "tree.png"
    proc = _render_without_dot(tmp_path, str(png))
    assert proc.returncode == 0, proc.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    m = re.search(r'viewBox="0 0 ([\d.]+) ([\d.]+)"', text)
    assert m is not None
    assert width == pytest.approx(float(m.group(1)) * 2, rel=0.02)  # 144 dpi = 2 px per pt
    assert height == pytest.approx(float(m.group(2)) * 2, rel=0.02)
    proc = _render_without_dot(tmp_path, str(tmp_path / "g.svg"), "--engine", "graphviz")
    assert proc.returncode == 2
    assert "apt-get install graphviz" in proc.stderr and "--engine python" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz's dot is not installed")
def test_render_uses_graphviz_when_present(tmp_path, capsys) -> None:
    from bt_assembly.cli import main

    out = tmp_path / "tree.svg"
    assert main(["render", ASSEMBLY, "-o", str(out)]) == 0
    assert "graphviz" in out.read_text().lower()
    assert main(["render", ASSEMBLY, "-o", str(out), "--engine", "python"]) == 0
    assert "graphviz" not in out.read_text().lower()


def test_css_colour_maps_x11_greys() -> None:
    assert treelayout.css_colour("gray20") == "#333333"
    assert treelayout.css_colour("gray") == "gray"
