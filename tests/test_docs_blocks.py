"""docs/blocks.md: every python snippet runs as written, prints exactly the block that follows it on
the page, and what it prints agrees with traces derived here by hand.

The snippets run on the 1-D LQR of the page, ``x_{t+1} = x_t + u_t`` from ``x_0 = 0`` with the step
reward ``-(x_t^2 + u_t^2)``; the expected values below are its closed forms (``x_t = t`` under
``u = 1``, the proportional controller's geometric decay, the filter's sum) and hand-written traces
of the block semantics (gates one cycle after an alarm, restarts, holds), not outputs of the code.
"""
import ast
import contextlib
import io
import re
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "blocks.md").read_text()
PAIR = re.compile(r"```python\n(.*?)```\s*\nprints\n\n```text\n(.*?)```", flags=re.S)


def _snippets():
    """``{(section title, index in the section): (code, printed text on the page)}``."""
    out = {}
    for part in re.split(r"^## ", PAGE, flags=re.M)[1:]:
        title = part.split("\n", 1)[0].strip()
        for i, m in enumerate(PAIR.finditer(part)):
            out[(title, i)] = m.groups()
    return out


SNIPPETS = _snippets()


@pytest.fixture(scope="module")
def printed():
    """Run every snippet once, in its own namespace, from the repository root; return its stdout."""
    torch.set_num_threads(1)
    sys.path.insert(0, str(ROOT))
    res = {}
    for key, (code, _) in SNIPPETS.items():
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            exec(compile(code, f"docs/blocks.md {key}", "exec"), {"__name__": "docs_blocks_snippet"})
        res[key] = buf.getvalue()
    return res


def _values(text):
    """``label: literal`` lines -> ``{label: value}``."""
    out = {}
    for line in text.splitlines():
        label, value = line.split(": ", 1)
        out[label] = ast.literal_eval(value)
    return out


def _errors(text):
    """``Type: message`` lines -> ``[(Type, message)]``."""
    return [tuple(line.split(": ", 1)) for line in text.splitlines()]


def _check_errors(text, expected):
    got = _errors(text)
    assert len(got) == len(expected), text
    for (kind, msg), (want_kind, parts) in zip(got, expected):
        assert kind == want_kind, msg
        for p in parts:
            assert p in msg, f"{p!r} not in {msg!r}"


def test_every_snippet_is_followed_by_its_output():
    assert PAGE.count("```python") == len(SNIPPETS) == 12


def test_page_shows_what_the_snippets_print(printed):
    for key, (_, shown) in SNIPPETS.items():
        assert printed[key] == shown, f"docs/blocks.md {key}: the page shows\n{shown}\nthe snippet prints\n{printed[key]}"


def test_function_and_constant_blocks(printed):
    v = _values(printed[("FunctionBlock and ConstantBlock", 0)])
    T = range(6)
    assert v["x"] == pytest.approx([3 * (1 - 0.5 ** t) for t in T])     # x_{t+1} = x_t + 0.5 (3 - x_t)
    assert v["e"] == pytest.approx([3 * 0.5 ** t for t in T])
    assert v["u"] == pytest.approx([1.5 * 0.5 ** t for t in T])
    assert v["alarm raised"] == [3 * 0.5 ** t < 0.5 for t in T]            # |e| < 0.5 from t = 3 on
    _check_errors(printed[("FunctionBlock and ConstantBlock", 1)], [
        ("ShapeMismatchError", ["block 'K'", "size 2", "give 1"]),
        ("ShapeMismatchError", ["block 'f'", "failed on an input of size 1"]),
        ("UnconnectedInputError", ["block 'f'", "no data input", "g.data(<source>, 'f')"]),
        ("EdgeError", ["block 'sp' (ConstantBlock)", "['state']"]),
        ("RuntimeError", ["block 'ev'", "[1, 1, 2]", "expected [1, 1, 1]"]),
    ])


def test_delay_block(printed):
    text = printed[("DelayBlock", 0)]
    v = _values("\n".join(text.splitlines()[:2]))
    y = [sum(0.5 ** (t - k) * k for k in range(t + 1)) for t in range(6)]   # y_t = 0.5 y_{t-1} + t
    assert v["y"] == pytest.approx(y)
    assert v["y_z"] == pytest.approx([0.0] + y[:-1])
    _check_errors(text.splitlines()[2], [("CycleError", ["y -> f -> y", "DelayBlock(in_dim="])])


def test_control_block_two_levels(printed):
    v = _values(printed[("ControlBlock", 0)])
    # hand trace: u = clip(sp - x, -1, 1); C_L ends its episode where sp - x = 0 (t = 3, 7) with u = 0
    x = [0, 1, 2, 3, 3, 4, 5, 6, 6, 7]
    u = [1, 1, 1, 0, 1, 1, 1, 0, 1, 1]
    assert all(x[t + 1] == x[t] + u[t] for t in range(9))                     # the dynamics
    assert v["x"] == x and v["u"] == u
    assert v["C_L n"] == [0, 1, 2, 3, 0, 1, 2, 3, 0, 1]
    assert v["C_L alarm raised"] == [0, 0, 0, 1, 0, 0, 0, 1, 0, 0]
    assert v["C_H decision"] == [1, 0, 0, 0, 1, 0, 0, 0, 1, 0]                # one cycle after each alarm
    assert v["C_H out"] == [3] * 4 + [6] * 4 + [9] * 2                        # x + 3 at its decisions
    step_reward = [-(x[t] ** 2 + u[t] ** 2) for t in range(10)]
    assert v["C_H transitions"] == {"state": [0, 3], "action": [3, 6],
                                    "reward": [sum(step_reward[0:4]), sum(step_reward[4:8])],
                                    "n_steps": [4, 4]}
    assert v["C_H transitions"]["reward"] == [-17, -89]


def test_control_block_stateful_policy(printed):
    v = _values(printed[("ControlBlock", 1)])
    assert v["k"] == [1 + t // 3 for t in range(8)]                          # horizon 2: 3 cycles per episode


def test_control_block_errors(printed):
    _check_errors(printed[("ControlBlock", 2)], [
        ("UnconnectedInputError", ["control block 'C'", "no reward edge", "g.reward(<source>, 'C')"]),
        ("EdgeError", ["alarm edge 'C' -> 'C_H'", "raises no alarm"]),
        ("EdgeError", ["reward edge 'reward' -> 'C'", "one reward edge"]),
        ("ShapeMismatchError", ["reward edge 'r2' -> 'C'", "size 1, got 2"]),
        ("EdgeError", ["reward edge 'action' -> 'C'", "no reward"]),
    ])


def test_reward_accumulator_modes(printed):
    v = _values(printed[("RewardAccumulator", 0)])
    gamma = 0.5
    r = [0.0] + [-((t - 1) ** 2 + 1) for t in range(1, 8)]   # reward interface under u = 1 (x_t = t)

    def trace(weight, mean=False):
        out = [0.0]
        for t in range(1, 8):
            d = 3 * ((t - 1) // 3)              # the decision this cycle's reward belongs to (0, 3, 6)
            s = sum(weight(j, d) * r[j] for j in range(d + 1, t + 1))
            out.append(s / (t - d) if mean else s)
        return out

    assert v["sum"] == pytest.approx(trace(lambda j, d: 1.0), abs=1e-4)
    assert v["discounted"] == pytest.approx(trace(lambda j, d: gamma ** (j - d - 1)), abs=1e-4)
    assert v["mean"] == pytest.approx(trace(lambda j, d: 1.0, mean=True), abs=1e-4)
    assert v["episode_discounted"] == pytest.approx(trace(lambda j, d: gamma ** (j - 1)), abs=1e-4)
    assert v["steps"] == [0] + [t - 3 * ((t - 1) // 3) for t in range(1, 8)]
    assert v["sum"][3] == -8 and v["discounted"][3] == -3.25            # the page's worked values


def test_linear_reward_block(printed):
    v = _values(printed[("LinearRewardBlock", 0)])
    assert v["x"] == [0.0, 1.0, 2.0, 3.0, 4.0]                              # u = 1 from x_0 = 0
    assert v["R"] == [1 + 2 * t + 3 * t * t for t in range(5)]               # [1, x, x^2] . [1, 2, 3]
    assert v["C rewards"] == [1 + 2 * t + 3 * t * t for t in range(1, 5)]    # read at the next decision
    assert v["two runs at x = 2"] == [17.0, 4.0]                             # run 1: x^2


def test_hold_block(printed):
    v = _values(printed[("HoldBlock", 0)])
    assert v["H"] == [3 * (t // 3) for t in range(8)]       # latches x_t = t where the alarm arrives (t = 3, 6)
    assert v["H0"] == [0.0] * 8                             # no alarm edge: only the first state


def test_selector_block(printed):
    v = _values(printed[("SelectorBlock", 0)])
    x = [0, 1, 2, 3, 2, 3, 2, 3]
    u = [1 if xt < 3 else -1 for xt in x]                   # chain 0 (up) below 3, chain 1 (down) from 3
    assert all(x[t + 1] == x[t] + u[t] for t in range(7))
    assert v["x"] == x and v["u"] == u
    assert v["up decision"] == [int(xt < 3) for xt in x]    # decides only where its chain is selected
    assert v["up alarm raised"] == [0, 0, 1, 0, 0, 0, 0, 0]  # n = 2 at t = 2; later episodes are cut by re-entry
    assert v["up n"] == [0, 1, 2, 0, 0, 1, 1, 1]
    assert v["neg"] == [0, 0, 0, -3, -3, -3, -3, -3]         # computed at t = 3, 5, 7 on x = 3, held between
    _check_errors(printed[("SelectorBlock", 1)], [
        ("EdgeError", ["data edge 'state' -> 'A'", "chain 0 of selector 'sel'"]),
        ("ShapeMismatchError", ["selector 'sel'", "chain index", "got 2"]),
        ("ShapeMismatchError", ["selector 'sel'", "{'A': 1, 'B': 2}"]),
        ("EdgeError", ["block 'A' is in two selector chains"]),
    ])


def test_write_your_own_block(printed):
    lines = printed[("Write your own block", 0)].splitlines()
    v = _values(lines[0])
    # out_t = sum of x_k = k since the last restart (t = 0, then the alarms received at t = 3, 6)
    assert v["I"] == [sum(range(3 * (t // 3), t + 1)) for t in range(8)]
    assert lines[1].split() == ["3.", "I", "(Integrator,", "out", "1)"]
