"""Export one task's network: BIF and XMLBIF files with its tables, or a drawing (SVG, PNG).

The files are written for other tools (pyAgrum, pgmpy, GeNIe, JavaBayes): identifier-only node
and state names, every CPT row spelled out with its parent states (BIF) or in XMLBIF 0.3's order
(the FOR variable fastest, then the last GIVEN), full float precision, the pair's evidence in a
comment, and a `position` property from the same layered layout as the drawing.

A table set whose rows do not sum to one (the thesis-as-run H table) is refused for BIF and
XMLBIF: readers renormalise such rows silently, which would change every success rate. It can
still be drawn.
"""

from __future__ import annotations

import io
import re
import textwrap
from pathlib import Path
from typing import Literal, cast
from xml.etree import ElementTree as ET

import numpy as np

from bnmrta.core.network import Node, TaskNetwork, posterior_success
from bnmrta.io.files import write_atomic

Format = Literal["bif", "xmlbif", "svg", "png"]
FORMATS: tuple[Format, ...] = ("bif", "xmlbif", "svg", "png")

#: Horizontal and vertical spacing of the layered layout, in drawing units (inches at scale 1).
_DX, _DY = 2.0, 1.5
#: Pixels per layout unit in the `position` property that GeNIe / JavaBayes read.
_PX = 80


class UnnormalisedExportError(ValueError):
    """The network's tables do not sum to one, so it cannot go to a BIF or XMLBIF file."""


def _num(x: float) -> str:
    """Shortest text that reads back as the same double."""
    return repr(float(x))


def _network_id(net: TaskNetwork) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", f"task_{net.task_id}_robot_{net.robot_id}")


def _header_lines(net: TaskNetwork) -> list[str]:
    ev = ", ".join(f"{k}={v}" for k, v in net.evidence_states().items())
    return [f"bnmrta task network: task {net.task_id}, robot {net.robot_id}, "
            f"table set {net.table_set!r}",
            f"evidence of the pair: {ev}",
            "success rate = P(C=Yes, H=Yes | evidence)"]


def check_exportable(net: TaskNetwork) -> None:
    """Refuse a network with unnormalised rows, naming the table set, node and row."""
    bad = net.unnormalised_rows()
    if not bad:
        return
    name, row, total = bad[0]
    node = net.node(name)
    at = ", ".join(f"{p}={net.node(p).states[i]}" for p, i in zip(node.parents, row, strict=True))
    raise UnnormalisedExportError(
        f"table set {net.table_set!r} is not normalised (node {name}, row {at or '-'} sums to "
        f"{total:.6g}, {len(bad)} such rows); BIF/XMLBIF readers would renormalise it silently, "
        f"so it is not exported: use a normalised table set such as 'expert' (--cpts expert) "
        f"or draw it as svg/png")


# --------------------------------------------------------------------------- layout
def layout(net: TaskNetwork) -> dict[str, tuple[float, float]]:
    """Layered positions (x, y), y up, as in Figs. 6.1-6.3: robot and skill nodes on top, the
    cost branch on the left, the skill branch on the right, H at the bottom."""
    pos: dict[str, tuple[float, float]] = {
        "A": (0.0, 4 * _DY), "B": (_DX, 4 * _DY), "C": (0.5 * _DX, 3 * _DY),
        # D one step left of C, so that the long C -> H arrow passes clear of D and F.
        "E": (-_DX, 2 * _DY), "D": (0.0, 2 * _DY), "F": (-0.5 * _DX, 1 * _DY),
    }
    xs = []
    for i, skill in enumerate(net.skills):
        j, k = net.skill_nodes(skill)
        x = (2.0 + i) * _DX
        pos[j] = (x, 4 * _DY)
        pos[k] = (x, 3 * _DY)
        xs.append(x)
    xg = sum(xs) / len(xs)
    pos["G"] = (xg, 2 * _DY)
    pos["H"] = ((pos["F"][0] + xg) / 2, 0.0)
    return pos


def _pixel_position(p: tuple[float, float], top: float, left: float) -> str:
    return f"({round((p[0] - left) * _PX)}, {round((top - p[1]) * _PX)})"


# --------------------------------------------------------------------------- BIF
def _rows(node: Node) -> list[tuple[tuple[int, ...], list[float]]]:
    shape = node.cpt.shape[:-1]
    return [(idx, [float(v) for v in node.cpt[idx]]) for idx in np.ndindex(*shape)]


def network_to_bif(net: TaskNetwork) -> str:
    """The network in the Interchange Format (BIF 0.15) with every row written out."""
    check_exportable(net)
    pos = layout(net)
    top = max(y for _, y in pos.values())
    left = min(x for x, _ in pos.values())
    out = [f"// {line}" for line in _header_lines(net)]
    out += [f"network {_network_id(net)} {{", "}", ""]
    for n in net.nodes:
        out += [f"variable {n.name} {{",
                f"  type discrete [ {n.card} ] {{ {', '.join(n.states)} }};",
                f"  property label = {n.label} ;",
                f"  property position = {_pixel_position(pos[n.name], top, left)} ;",
                "}"]
    out.append("")
    for n in net.nodes:
        if not n.parents:
            out += [f"probability ( {n.name} ) {{",
                    f"  table {', '.join(_num(v) for v in n.cpt)};", "}"]
            continue
        out.append(f"probability ( {n.name} | {', '.join(n.parents)} ) {{")
        for idx, vals in _rows(n):
            states = ", ".join(net.node(p).states[i] for p, i in zip(n.parents, idx, strict=True))
            out.append(f"  ({states}) {', '.join(_num(v) for v in vals)};")
        out.append("}")
    return "\n".join(out) + "\n"


# --------------------------------------------------------------------------- XMLBIF
def network_to_xmlbif(net: TaskNetwork) -> str:
    """The network in XMLBIF 0.3 (JavaBayes / Weka / pgmpy / GeNIe)."""
    check_exportable(net)
    pos = layout(net)
    top = max(y for _, y in pos.values())
    left = min(x for x, _ in pos.values())
    bif = ET.Element("BIF", VERSION="0.3")
    network = ET.SubElement(bif, "NETWORK")
    ET.SubElement(network, "NAME").text = _network_id(net)
    for n in net.nodes:
        var = ET.SubElement(network, "VARIABLE", TYPE="nature")
        ET.SubElement(var, "NAME").text = n.name
        for s in n.states:
            ET.SubElement(var, "OUTCOME").text = s
        ET.SubElement(var, "PROPERTY").text = f"label = {n.label}"
        ET.SubElement(var, "PROPERTY").text = (
            f"position = {_pixel_position(pos[n.name], top, left)}")
    for n in net.nodes:
        d = ET.SubElement(network, "DEFINITION")
        ET.SubElement(d, "FOR").text = n.name
        for p in n.parents:
            ET.SubElement(d, "GIVEN").text = p
        # C order of (parents..., child): the child fastest, then the last parent.
        ET.SubElement(d, "TABLE").text = " ".join(_num(v) for v in n.cpt.ravel(order="C"))
    ET.indent(bif, space="  ")
    comments = "\n".join(f"<!-- {line.replace('--', '-')} -->" for line in _header_lines(net))
    body = ET.tostring(bif, encoding="unicode")
    return f'<?xml version="1.0" encoding="UTF-8"?>\n{comments}\n{body}\n'


# --------------------------------------------------------------------------- drawing
def _fmt_p(x: float) -> str:
    return f"{x:.3g}"


def cpt_summary(net: TaskNetwork, node: Node, max_rows: int = 4) -> list[str]:
    """A few short lines about a node's CPT: the rows the evidence selects, or their range."""
    ev = net.evidence
    col = ev.get(node.name, 0)
    first = node.states[col]
    if not node.parents:
        if node.card <= max_rows:
            return [" / ".join(_fmt_p(v) for v in node.cpt)]
        if np.ptp(node.cpt) < 1e-12:
            return [f"uniform over {node.card}"]
        return [f"{_fmt_p(node.cpt.min())}..{_fmt_p(node.cpt.max())}"]
    fixed = tuple(ev.get(p) for p in node.parents)
    rows = [(idx, float(node.cpt[(*idx, col)])) for idx in np.ndindex(*node.cpt.shape[:-1])
            if all(f is None or f == i for f, i in zip(fixed, idx, strict=True))]
    if len(rows) > max_rows:
        vals = [v for _, v in rows]
        return [f"P({first}|..) in", f"[{_fmt_p(min(vals))}, {_fmt_p(max(vals))}], "
                                     f"{len(rows)} rows"]
    out = []
    for idx, v in rows:
        given = ",".join(f"{p}={net.node(p).states[i]}"
                         for p, i in zip(node.parents, idx, strict=True) if p not in ev)
        out.append(f"P({first}|{given or 'evidence'})={_fmt_p(v)}")
    return out


def draw_network(net: TaskNetwork, fmt: Literal["svg", "png"], cpts: bool = False) -> bytes:
    """A layered drawing of the network: ellipses, arrows, observed nodes shaded with their
    state, the query nodes C and H outlined; with `cpts`, a short table summary per node."""
    from matplotlib import rc_context
    from matplotlib.figure import Figure
    from matplotlib.patches import Ellipse, FancyArrowPatch

    pos = layout(net)
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    x0, x1 = min(xs) - 1.2, max(xs) + 1.2
    y0, y1 = min(ys) - (1.1 if cpts else 0.6), max(ys) + 0.9
    scale = 1.05
    fig = Figure(figsize=((x1 - x0) * scale, (y1 - y0) * scale))
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.axis("off")
    w, h = 1.75, 0.9
    patches: dict[str, Ellipse] = {}
    for n in net.nodes:
        observed = n.name in net.evidence
        query = n.name in ("C", "H")
        e = Ellipse(pos[n.name], w, h, facecolor="#d9d9d9" if observed else "white",
                    edgecolor="black", linewidth=2.2 if query else 1.0, zorder=2)
        ax.add_patch(e)
        patches[n.name] = e
        x, y = pos[n.name]
        lines = textwrap.wrap(n.label, 18) or [""]
        if observed:
            lines.append(f"= {n.state_labels[net.evidence[n.name]]}")
        ax.text(x, y + 0.2, n.name, ha="center", va="center", fontsize=10,
                fontweight="bold", zorder=3)
        ax.text(x, y - 0.1, "\n".join(lines), ha="center", va="center", fontsize=6.5,
                zorder=3, linespacing=1.1)
        if cpts:
            ax.text(x, y - h / 2 - 0.05, "\n".join(cpt_summary(net, n)), ha="center",
                    va="top", fontsize=5, family="monospace", color="#333333", zorder=3,
                    bbox={"boxstyle": "square,pad=0.1", "facecolor": "white",
                          "edgecolor": "none"})
    for parent, child in net.edges:
        ax.add_patch(FancyArrowPatch(pos[parent], pos[child], patchA=patches[parent],
                                     patchB=patches[child], arrowstyle="-|>",
                                     mutation_scale=11, linewidth=0.9, color="#222222",
                                     zorder=1))
    rate = posterior_success(net)
    note = "" if net.normalised else "  [tables not normalised]"
    ax.text(x0 + 0.1, y1 - 0.15,
            f"Task {net.task_id}, robot {net.robot_id}, table set '{net.table_set}'{note}\n"
            f"P(C=Yes, H=Yes | evidence) = {rate:.6f}", ha="left", va="top", fontsize=8)
    title = f"bnmrta network of task {net.task_id} for robot {net.robot_id}"
    meta: dict[str, str | None] = ({"Date": None, "Title": title} if fmt == "svg"
                                   else {"Software": None, "Title": title})
    buf = io.BytesIO()
    # Text stays text in the SVG (searchable, editable), and ids are stable between runs.
    with rc_context({"svg.fonttype": "none", "svg.hashsalt": "bnmrta"}):
        fig.savefig(buf, format=fmt, metadata=meta, dpi=150)
    return buf.getvalue()


# --------------------------------------------------------------------------- entry points
def render(net: TaskNetwork, fmt: str, cpts: bool = False) -> bytes:
    """The file content of `net` in `fmt` (bif, xmlbif, svg or png)."""
    if fmt == "bif":
        return network_to_bif(net).encode("utf-8")
    if fmt == "xmlbif":
        return network_to_xmlbif(net).encode("utf-8")
    if fmt in ("svg", "png"):
        return draw_network(net, cast(Literal["svg", "png"], fmt), cpts)
    raise ValueError(f"unknown export format {fmt!r} (one of {', '.join(FORMATS)})")


def export_network(net: TaskNetwork, fmt: str, path: str | Path, cpts: bool = False) -> None:
    """Write `net` to `path` in `fmt`, atomically (nothing is written when it is refused)."""
    write_atomic(path, render(net, fmt, cpts))
