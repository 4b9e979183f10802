"""Every malformed graph raises a specific GraphError whose message names the block, the edge and the fix."""
import pytest
import torch

from hcgl_torchrl import (ACTION, REWARD, STATE, ControlBlock, ControlGraph, DelayBlock, FunctionBlock, HoldBlock,
                          RewardAccumulator)
from hcgl_torchrl.graph import (CycleError, DuplicateBlockError, EdgeError, NoActionDriverError,
                                ShapeMismatchError, UnconnectedInputError, UnknownBlockError)


class Rec:
    def observe(self, data):
        return None


def ident():
    return FunctionBlock(lambda x: x)


def test_cycle_outside_action_interface():
    g = ControlGraph()
    g.add("a", ident()).add("b", ident()).add("c", ident())
    g.data(STATE, "a").data("c", "a").data("a", "b").data("b", "c").data("c", ACTION)
    with pytest.raises(CycleError, match=r"a -> b -> c -> a.*DelayBlock") as err:
        g.compile(state_dim=1, action_dim=2)
    assert "hold" not in str(err.value)  # a hold reads its input in the same cycle: no fix for a loop
    assert "g.alarm" not in str(err.value)  # no control block in the loop: alarms are no fix either


def test_cycle_fix_named_in_the_error_compiles():
    """The error's suggested fix, applied literally, gives a graph that compiles."""
    def loop(delay):
        g = ControlGraph()
        g.add("f", FunctionBlock(lambda x, y: x + y, split_inputs=True)).add("g", ident())
        g.data(STATE, "f").data("g", "f").data("g", ACTION)
        if delay:
            g.add("f_z", DelayBlock(in_dim=1)).data("f", "f_z").data("f_z", "g")
        else:
            g.data("f", "g")
        return g
    with pytest.raises(CycleError, match=r"g\.add\('f_z', DelayBlock\(in_dim=<size of the output of 'f'>\)\) with "
                                         r"g\.data\('f', 'f_z'\)\.data\('f_z', 'g'\)"):
        loop(False).compile(state_dim=1, action_dim=1)
    # g reads last cycle's f, so it runs first; f_z stores f for the next cycle
    assert loop(True).compile(state_dim=1, action_dim=1).order == ["g", "f", "f_z"]


def test_cycle_through_a_control_block_mentions_alarm_edges():
    g = ControlGraph()
    g.add("hi", ControlBlock(lambda x: x)).add("lo", ControlBlock(lambda x: x, horizon=3))
    g.data(STATE, "hi").data("lo", "hi").data("hi", "lo").data("lo", ACTION)
    with pytest.raises(CycleError, match=r"replace the data edge with g\.alarm"):
        g.compile(state_dim=1, action_dim=1)


def test_alarm_and_action_edges_do_not_make_cycles():
    g = ControlGraph()
    g.add("hi", ControlBlock(lambda x: x)).add("lo", ControlBlock(lambda x: x[..., :1], horizon=3))
    g.data(STATE, "hi").data(ACTION, "hi").data("hi", "lo").data("lo", ACTION).alarm("lo", "hi")
    pol = g.compile(state_dim=1, action_dim=1)
    assert pol.order == ["hi", "lo"]


def test_unconnected_input():
    g = ControlGraph()
    g.add("phi", ident()).add("C", ControlBlock(lambda x: x))
    g.data("C", ACTION)
    with pytest.raises(UnconnectedInputError, match=r"block 'phi'.*g.data\(<source>, 'phi'\)"):
        g.compile(state_dim=1, action_dim=1)


def test_learner_without_reward_edge():
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: x, learner=Rec()))
    g.data(STATE, "C").data("C", ACTION)
    with pytest.raises(UnconnectedInputError, match=r"'C' has a learner but no reward edge.*g.reward"):
        g.compile(state_dim=1, action_dim=1)


def test_input_shape_mismatch():
    g = ControlGraph()
    g.add("lin", FunctionBlock(torch.nn.Linear(3, 1)))
    g.data(STATE, "lin").data("lin", ACTION)
    with pytest.raises(ShapeMismatchError, match=r"block 'lin' expects an input of size 3.*give 4: state \(4\)"):
        g.compile(state_dim=4, action_dim=1)


def test_action_shape_mismatch():
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: x))
    g.data(STATE, "C").data("C", ACTION)
    with pytest.raises(ShapeMismatchError, match=r"action interface expects size 1.*C \(2\)"):
        g.compile(state_dim=2, action_dim=1)


def test_reward_must_be_scalar():
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: x[..., :1], learner=Rec()))
    g.data(STATE, "C").data("C", ACTION).reward(STATE, "C")
    with pytest.raises(ShapeMismatchError, match=r"reward edge 'state' -> 'C'.*size 1, got 3"):
        g.compile(state_dim=3, action_dim=1)


def test_nothing_drives_action():
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: x))
    g.data(STATE, "C")
    with pytest.raises(NoActionDriverError, match=r"g.data\(<block>, 'action'\)"):
        g.compile(state_dim=1, action_dim=1)


def test_duplicate_block_names():
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: x))
    with pytest.raises(DuplicateBlockError, match=r"'C' already exists \(ControlBlock\).*rename the new HoldBlock"):
        g.add("C", HoldBlock())
    with pytest.raises(DuplicateBlockError, match="reserved"):
        g.add("action", HoldBlock())


@pytest.mark.parametrize("kind", ["alarm", "reward"])
def test_edge_from_missing_block(kind):
    g = ControlGraph()
    g.add("C", ControlBlock(lambda x: x, learner=Rec()))
    g.data(STATE, "C").data("C", ACTION).connect("ghost", "C", kind)
    with pytest.raises(UnknownBlockError, match=rf"{kind} edge 'ghost' -> 'C'.*source 'ghost'.*g.add\('ghost'"):
        g.compile(state_dim=1, action_dim=1)


def test_alarm_from_block_without_alarm():
    g = ControlGraph()
    g.add("phi", ident()).add("C", ControlBlock(lambda x: x))
    g.data(STATE, "phi").data("phi", "C").data("C", ACTION).alarm("phi", "C")
    with pytest.raises(EdgeError, match=r"alarm edge 'phi' -> 'C': 'phi' raises no alarm.*"
                                        r"FunctionBlock\(fn, alarm=predicate\)"):
        g.compile(state_dim=1, action_dim=1)


def test_failing_block_is_named():
    g = ControlGraph()
    g.add("bad", FunctionBlock(lambda x: x @ torch.zeros(5, 1)))
    g.data(STATE, "bad").data("bad", ACTION)
    with pytest.raises(ShapeMismatchError, match=r"block 'bad' failed on an input of size 2"):
        g.compile(state_dim=2, action_dim=1)


def test_accumulator_arguments():
    with pytest.raises(ValueError, match="mode must be one of"):
        RewardAccumulator("max")
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\]"):
        RewardAccumulator("discounted", 1.5)


@pytest.mark.parametrize("make", [ident, lambda: DelayBlock(in_dim=1)])
def test_alarm_into_a_block_that_reads_none_is_refused(make):
    """Only control blocks, holds and accumulators act on alarms; an alarm edge into any other block
    would be silently ignored, so compile refuses it and names the blocks that read alarms."""
    g = ControlGraph()
    g.add("C", ControlBlock(torch.nn.Linear(1, 1), horizon=3)).add("f", make())
    g.data(STATE, "C").data("C", "f").data("f", ACTION).alarm("C", "f")
    with pytest.raises(EdgeError, match=r"alarm edge 'C' -> 'f': 'f' \(\w+Block\) does not read alarms.*HoldBlock"):
        g.compile(state_dim=1, action_dim=1)


def test_a_user_source_block_needs_no_data_input():
    """A block with ``accepts_inputs = False`` (like ConstantBlock) compiles without data edges and
    must declare its out_dim; its output reaches the action interface."""
    from tensordict import TensorDict

    from hcgl_torchrl import keys as K
    from hcgl_torchrl.blocks import Block

    class Ramp(Block):
        kind = "ramp"
        accepts_inputs = False

        def forward(self, td):
            td.set(K.out_key(self.name), torch.full((*td.batch_size, 1), 2.0))
            return td

    g = ControlGraph().add("s", Ramp(out_dim=1))
    g.data("s", ACTION)
    out = g.compile(state_dim=1, action_dim=1)(TensorDict({"observation": torch.zeros(1, 1, 1)}, [1, 1]))
    assert out["action"].tolist() == [[[2.0]]]
    with pytest.raises(ShapeMismatchError, match=r"block 's' \(Ramp\) takes no input, so it must declare its out_dim"):
        ControlGraph().add("s", Ramp()).data("s", ACTION).compile(state_dim=1, action_dim=1)
