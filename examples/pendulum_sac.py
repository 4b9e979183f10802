"""The Pendulum-v1 agent of ``pendulum_hcgl.py`` with a SAC low level (docs/tutorial.md, step 3).

Only C_L changes: its policy and learner come from TorchRL's ``SACLoss`` through the loss learner
(``sac_learner``: per-run stacked networks, a replay buffer of C_L's induced transitions, SMDP
``gamma^N`` targets); the rest of the graph is the one of ``pendulum_hcgl.py``.

    python examples/pendulum_sac.py --epochs 10
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pendulum_hcgl import high_level, main, pendulum_graph  # noqa: E402
from hcgl_torchrl.learners.torchrl_loss import sac_learner  # noqa: E402


def make_agent(runs, seed=0, initial_size=500):
    """C_L: SAC (TanhNormal actor in [-2, 2], two Q-networks, fixed entropy weight 0.1); no update
    before each run's replay buffer holds ``initial_size`` transitions."""
    sac = sac_learner(2, [-2.0], [2.0], runs, hidden=(64, 64), alpha=0.1, lr=1e-3, batch_size=128,
                      initial_size=initial_size, updates_per_decision=0.5, gamma=0.99, seed=seed + 2)
    return pendulum_graph(high_level(runs, seed), sac.policy, sac)


if __name__ == "__main__":
    main(agent_factory=make_agent, description=__doc__)
