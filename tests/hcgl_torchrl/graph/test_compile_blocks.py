"""compile() leaves the blocks it is given untouched (one block may sit in two graphs, one graph may be
compiled twice), and an exception inside a block names the block.  Expected values by hand on the
tiny env x' = x + u (conftest.TinyEnv)."""
import pytest
import torch

from hcgl_torchrl.blocks import ControlBlock, FunctionBlock
from hcgl_torchrl.graph import ACTION, STATE, ControlGraph


def wiring(b):
    return (b.name, list(b.input_keys), list(b.in_keys), list(b.out_keys), b.out_dim, b.reward_key)


def observations(pol, env, steps):
    td = pol.wrap_env(env).rollout(steps, pol, break_when_any_done=False)
    return td["next", "observation"].reshape(-1).tolist()


def test_compile_leaves_blocks_untouched_and_shares_what_they_hold(tiny_env):
    double = torch.nn.Linear(1, 1, bias=False)
    torch.nn.init.constant_(double.weight, 2.0)
    phi = FunctionBlock(double)
    ctl = ControlBlock(lambda x: x)
    before = wiring(phi), wiring(ctl)
    g = ControlGraph().add("phi", phi).add("C", ctl).data(STATE, "phi").data("phi", "C").data("C", ACTION)
    pol = g.compile(env=tiny_env([1.0]))
    assert (wiring(phi), wiring(ctl)) == before == ((None, [], [], [], None, None),) * 2
    assert pol.block("phi") is not phi and pol.block("phi").name == "phi" and pol.block("phi").out_dim == 1
    assert pol.block("phi").fn is phi.fn and pol.block("C").policy is ctl.policy
    assert next(pol.parameters()) is double.weight      # the parameters are the user's, not copies


def test_one_block_in_two_graphs(tiny_env):
    """A: x -> phi = 2x -> action: x = 1, 3, 9.  B: x -> pre = x + 1 -> psi (the same block) -> action:
    x = 1, 5, 17.  Before, compiling B rewired the block to read ``pre`` in A too."""
    shared = FunctionBlock(lambda x: 2 * x)
    a = ControlGraph().add("phi", shared).data(STATE, "phi").data("phi", ACTION)
    b = (ControlGraph().add("pre", FunctionBlock(lambda x: x + 1)).add("psi", shared)
         .data(STATE, "pre").data("pre", "psi").data("psi", ACTION))
    env = tiny_env([1.0])
    pol_a, pol_b = a.compile(env=env), b.compile(env=env)
    assert observations(pol_a, env, 2) == [3.0, 9.0]
    assert observations(pol_b, env, 2) == [5.0, 17.0]
    assert pol_a.block("phi").fn is pol_b.block("psi").fn is shared.fn


def test_a_graph_compiles_again_for_another_size():
    """The inferred output size belongs to one compile: size 1 first, then size 2 (before, the first
    compile's out_dim = 1 stayed on the block and the second compile refused action size 2)."""
    phi = FunctionBlock(lambda x: 3 * x)
    g = ControlGraph().add("phi", phi).data(STATE, "phi").data("phi", ACTION)
    one, two = g.compile(state_dim=1, action_dim=1), g.compile(state_dim=2, action_dim=2)
    assert (one.dims["phi"], two.dims["phi"], one.block("phi").out_dim, two.block("phi").out_dim) == (1, 2, 1, 2)
    assert phi.out_dim is None


def ship_errors(x):
    if bool((x > 2).any()):
        raise ValueError("heading out of range")
    return x


class Exploding(torch.nn.Module):
    def forward(self, x):
        raise ZeroDivisionError("no decision")


def test_an_error_in_a_function_block_names_the_block(tiny_env):
    """x = 1 -> action 1 -> x = 2 -> action 2 -> x = 4: the third cycle sees x = 4 > 2 and raises."""
    g = ControlGraph().add("phi", FunctionBlock(ship_errors, out_dim=1)).data(STATE, "phi").data("phi", ACTION)
    env = tiny_env([1.0])
    pol = g.compile(env=env)
    with pytest.raises(RuntimeError) as info:
        pol.wrap_env(env).rollout(3, pol, break_when_any_done=False)
    assert str(info.value) == "block 'phi' (FunctionBlock ship_errors) raised ValueError: heading out of range"
    assert isinstance(info.value.__cause__, ValueError)


def test_an_error_in_a_policy_names_the_control_block(tiny_env):
    g = ControlGraph().add("C_L", ControlBlock(Exploding(), out_dim=1)).data(STATE, "C_L").data("C_L", ACTION)
    env = tiny_env([1.0])
    pol = g.compile(env=env)
    with pytest.raises(RuntimeError, match=r"^block 'C_L' \(ControlBlock Exploding\) raised ZeroDivisionError: "
                                           r"no decision$"):
        pol.wrap_env(env).rollout(1, pol)
