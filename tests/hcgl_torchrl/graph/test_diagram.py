"""The Fig. 4.1 ship-steering graph drawn from code: nodes, order and thesis line styles."""
import re

import torch

from hcgl_torchrl.experiments import ship_steering_graph


def fig41():
    return ship_steering_graph(lambda x: x[..., :2], lambda e: e[..., :1]).compile(state_dim=4, action_dim=1)


def test_describe_order_and_connections():
    text = fig41().describe()
    order = re.findall(r"^\s+\d+\. (\S+)", text, flags=re.M)
    assert sorted(order) == sorted(["C_H", "phi", "C_L", "R_L", "R_gamma", "action"]) and order[-1] == "action"
    pos = {n: i for i, n in enumerate(order)}
    # every block after its inputs and its reward source (thesis §4.1.1)
    assert pos["R_gamma"] < pos["C_H"] < pos["phi"] < pos["C_L"] and pos["phi"] < pos["R_L"]
    assert re.search(r"alarm\s+C_L\s+C_H\s+1", text)
    assert re.search(r"reward\s+R_gamma\s+C_H\s+1", text)
    assert re.search(r"data\s+phi\s+C_L\s+2", text)


def test_mermaid_nodes_and_styles():
    m = fig41().to_mermaid()
    for node in ("C_H", "phi", "C_L", "R_L", "R_gamma"):
        assert f'b_{node}["{node}' in m
    assert "iface_state([x])" in m and "iface_action([u])" in m and "iface_reward([r])" in m
    edges = [ln.strip() for ln in m.splitlines() if "-->" in ln or "-.->" in ln]
    styles = dict(re.findall(r"linkStyle (\d+) stroke-dasharray: ([\d ]+)", m))
    kinds = {}
    for i, e in enumerate(edges):
        kinds[e] = "solid" if "-->" in e and "-.->" not in e else styles[str(i)]
    assert kinds["b_phi --> b_C_L"] == "solid"
    assert kinds["b_C_L --> iface_action"] == "solid"
    assert kinds["b_R_gamma -.->|reward| b_C_H"] == "2 3"       # dotted
    assert kinds["b_R_L -.->|reward| b_C_L"] == "2 3"
    assert kinds["b_C_L -.->|alarm| b_C_H"] == "8 3 2 3"      # dash-dot
    assert kinds["b_C_L -.->|alarm| b_R_gamma"] == "8 3 2 3"
    assert len(edges) == 11


def test_dot_styles():
    d = fig41().to_dot()
    assert re.search(r'b_phi -> b_C_L \[style=solid, class="data"\]', d)
    assert re.search(r'b_R_gamma -> b_C_H \[style=dotted, label="reward"', d)
    assert re.search(r'b_C_L -> b_C_H \[style=dashed, label="alarm", class="alarm"\]', d)
    assert d.count("->") == 11


def test_phi_errors_by_hand():
    from hcgl_torchrl.experiments import ship_errors
    import math
    # ship at (0, 0) heading pi/2 (east); set-point (10, 10): desired heading atan2(10, 10) = pi/4
    e = ship_errors(torch.tensor([[0.0, 0.0, math.pi / 2, 0.0]]), torch.tensor([[10.0, 10.0]]))
    torch.testing.assert_close(e, torch.tensor([[-math.pi / 4, math.sqrt(200.0)]]))


def test_selector_drawn_as_a_box_holding_its_chains():
    from hcgl_torchrl import ACTION, STATE, ControlBlock, ControlGraph, FunctionBlock, SelectorBlock

    g = ControlGraph()
    g.add("idx", FunctionBlock(lambda x: (x >= 3).float()))
    g.add("C_a", ControlBlock(lambda s: s, horizon=2)).add("C_b", ControlBlock(lambda s: -s, horizon=2))
    g.add("sel", SelectorBlock([["C_a"], ["C_b"]]))
    g.data(STATE, "idx").data("idx", "sel").data(STATE, "sel").data("sel", ACTION)
    pol = g.compile(state_dim=1, action_dim=1)
    dot, mm = pol.to_dot(), pol.to_mermaid()
    cluster = dot[dot.index("subgraph cluster_b_sel"):]
    cluster = cluster[:cluster.index("}")]
    assert "b_C_a [" in cluster and "b_C_b [" in cluster and "b_idx" not in cluster
    assert "b_sel -> b_C_a" in dot and "b_C_b -> b_sel" in dot
    sub = mm[mm.index("subgraph b_sel"):]
    assert sub.index("b_C_a[") < sub.index("end") and sub.index("b_C_b[") < sub.index("end")
