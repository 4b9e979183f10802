"""Text report and block diagrams of a control graph (thesis §4.3 figure conventions).

Line styles follow the thesis figures: data edges solid, reward edges dotted, alarm edges dash-dot.
Mermaid draws dash-dot with ``stroke-dasharray``; Graphviz has no dash-dot style, so DOT alarm
edges are ``dashed`` with the ``alarm`` label and ``class="alarm"`` (styled dash-dot by CSS in SVG).
The environment is one box holding the three interfaces ``x`` (state), ``u`` (action), ``r`` (reward)
and, next to them, every env entry read directly by an ``EnvKey`` source, labelled by its key
(``pixels``; a nested key as ``agent.pos``).
"""
from __future__ import annotations

from .. import keys as K
from ..blocks.selector import SelectorBlock
from .observation import EnvKey

__all__ = ["describe", "to_mermaid", "to_dot"]

_IFACE_LABEL = {K.STATE: "x", K.ACTION: "u", K.REWARD: "r"}
_MERMAID_DASH = {"data": None, "reward": "2 3", "alarm": "8 3 2 3"}
_DOT_STYLE = {"data": "solid", "reward": "dotted", "alarm": "dashed"}


def _safe(text):
    return "".join(c if c.isalnum() else "_" for c in text)


def _node_id(name):
    if isinstance(name, EnvKey):
        return "envkey_" + _safe(name.label)
    return f"iface_{name}" if name in K.INTERFACES else "b_" + _safe(name)


def _env_keys(graph):
    """The ``EnvKey`` sources of the graph, in edge order."""
    return list(dict.fromkeys(e.src for e in graph.edges if isinstance(e.src, EnvKey)))


def _name(x):
    """How ``describe`` names an edge end: a block or interface name, or ``EnvKey('pixels')``."""
    return repr(x) if isinstance(x, EnvKey) else x


def _chains(graph):
    return {n: b.chains for n, b in graph.blocks.items() if isinstance(b, SelectorBlock)}


def _implicit_edges(graph):
    """Data edges a selector implies: selector -> first chain block -> ... -> last -> selector."""
    out = []
    for s, chains in _chains(graph).items():
        for chain in chains:
            out.append(("data", s, chain[0]))
            out += [("data", a, b) for a, b in zip(chain, chain[1:])]
            out.append(("data", chain[-1], s))
    return out


def _all_edges(graph):
    return [(e.kind, e.src, e.dst) for e in graph.edges] + _implicit_edges(graph)


def _top_level(graph):
    """``(name, block, members)`` of every block outside selector chains; ``members`` lists the
    blocks of a selector's chains (``None`` for other blocks)."""
    in_chain = {b for cs in _chains(graph).values() for c in cs for b in c}
    for n, b in graph.blocks.items():
        if n not in in_chain:
            yield n, b, ([bn for chain in b.chains for bn in chain] if isinstance(b, SelectorBlock) else None)


def to_mermaid(graph) -> str:
    lines = ["flowchart LR", "  subgraph environment [Environment]"]
    for i in K.INTERFACES:
        lines.append(f"    {_node_id(i)}([{_IFACE_LABEL[i]}])")
    for k in _env_keys(graph):
        lines.append(f"    {_node_id(k)}([\"{k.label}\"])")
    lines.append("  end")
    for n, b, members in _top_level(graph):
        if members is None:
            lines.append(f"  {_node_id(n)}[\"{n}<br/><i>{b.kind}</i>\"]")
            continue
        lines.append(f"  subgraph {_node_id(n)} [{n}: selector]")
        lines += [f"    {_node_id(bn)}[\"{bn}<br/><i>{graph.blocks[bn].kind}</i>\"]" for bn in members]
        lines.append("  end")
    styles = []
    for i, (kind, s, d) in enumerate(_all_edges(graph)):
        arrow = "-->" if kind == "data" else "-.->"
        label = "" if kind == "data" else f"|{kind}|"
        lines.append(f"  {_node_id(s)} {arrow}{label} {_node_id(d)}")
        if _MERMAID_DASH[kind]:
            styles.append(f"  linkStyle {i} stroke-dasharray: {_MERMAID_DASH[kind]}")
    return "\n".join(lines + styles) + "\n"


def to_dot(graph) -> str:
    lines = ["digraph control_graph {", "  rankdir=LR;", '  node [shape=box, fontname="Helvetica"];',
             "  subgraph cluster_environment {", '    label="Environment";']
    for i in K.INTERFACES:
        lines.append(f'    {_node_id(i)} [label="{_IFACE_LABEL[i]}", shape=ellipse];')
    for k in _env_keys(graph):
        lines.append(f'    {_node_id(k)} [label="{k.label}", shape=ellipse];')
    lines.append("  }")
    for n, b, members in _top_level(graph):
        if members is None:
            lines.append(f'  {_node_id(n)} [label="{n}\\n({b.kind})"];')
            continue
        lines += [f"  subgraph cluster_{_node_id(n)} {{", f'    label="{n}: selector";',
                  f'    {_node_id(n)} [label="{n}", shape=point];']
        lines += [f'    {_node_id(bn)} [label="{bn}\\n({graph.blocks[bn].kind})"];' for bn in members]
        lines.append("  }")
    for kind, s, d in _all_edges(graph):
        extra = "" if kind == "data" else f', label="{kind}"'
        cls = f', class="{kind}"'
        lines.append(f"  {_node_id(s)} -> {_node_id(d)} [style={_DOT_STYLE[kind]}{extra}{cls}];")
    lines.append("}")
    return "\n".join(lines) + "\n"


def describe(compiled) -> str:
    """Evaluation order and connection table (like bdsim's ``report_schedule``)."""
    g = compiled.graph
    rows = ["Evaluation order:"]
    si = getattr(compiled, "state_interface", None)
    if si is not None:
        rows.append(f"   0. state interface x <- concatenation of {si.keys} (size {compiled.state_dim})")
    for i, n in enumerate(compiled.order, 1):
        if n.endswith("/tail"):
            rows.append(f"  {i:2d}. {n[:-5]} (selector output)")
            continue
        b = g.blocks[n]
        rows.append(f"  {i:2d}. {n} ({type(b).__name__}, out {compiled.dims.get(n, '?')})")
    rows.append(f"  {len(compiled.order) + 1:2d}. action interface <- {', '.join(compiled.drivers)}")
    rows.append("Connections:")
    rows.append(f"  {'kind':7s} {'from':14s} {'to':14s} size")
    for kind, s, d in _all_edges(g):
        size = 1 if kind == "alarm" else compiled.dims.get(s, compiled.dims.get(f"{s}/chain_in", "?"))
        size = list(size) if isinstance(size, tuple) else size
        rows.append(f"  {kind:7s} {_name(s):14s} {_name(d):14s} {size}")
    return "\n".join(rows)
