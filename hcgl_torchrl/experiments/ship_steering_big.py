"""Ship steering, big field (thesis §4.3.1 "Big environment"): an evaluation of a saved agent on
the *first* episode of every environment.

``+exp=ship_steering_big`` (HCGL, Fig. 4.1 with the big settings; conf/agent/ship_steering_big_hcgl.yaml)
and ``+exp=ship_steering_big_ghavamzadeh`` (Fig. 4.3; :mod:`.ghavamzadeh`) need no code of their
own.  :func:`first_episode_eval` gives the figure of the thesis's protocol (every episode starts
uniformly over the field and runs to its end with the policy fixed) for a saved agent, with any
number of fresh environments: each of ``E`` environments per run plays one episode, learning off,
and J / L average those ``E`` episodes.  It was written when the trainer's evaluation averaged
each run's first episodes *to finish*, which favoured short ones; the trainer now averages the
first ``eval_episodes`` in start order (:mod:`hcgl_torchrl.runtime.episodes`), which with
``eval_episodes = E`` is the same protocol on the trainer's own environments.

    python -m hcgl_torchrl.experiments.ship_steering_big /tmp/runs/big_hcgl --envs 50
"""
from __future__ import annotations

import argparse
import json

import torch

__all__ = ["first_episode_eval"]


def first_episode_eval(run_dir, envs: int = 50, seed: int = 12345, steps_per_batch: int = 100,
                       max_batches: int = 60) -> dict:
    """J and L per run over the first episode of each of ``envs`` fresh environments (learning off,
    policies as in the trainer's evaluation), from ``run_dir``'s last checkpoint.

    Returns ``{"J": [R], "L": [R], "J_mean", "J_std", "L_mean", "L_std", "envs", "epoch"}``.
    """
    from envs import ShipSteeringEnv
    from torchrl.collectors import Collector

    from ..runtime.episodes import EpisodeTracker
    from ..runtime.outputs import RunDir

    if isinstance(envs, bool) or not isinstance(envs, int) or envs <= 0:
        raise ValueError(f"first_episode_eval: envs must be a positive int, got {envs!r}")
    state = RunDir.load_checkpoint(run_dir)
    agent, old_env = state["agent"], state["env"]
    R = int(old_env.batch_size[0])
    params = old_env.params
    env = ShipSteeringEnv([R, envs], params=params, seed=seed, dtype=old_env.dtype_)
    tenv = agent.wrap_env(env)
    agent.train(False)
    agent.reset_induced()
    # one "run" per environment: its list of episodes in time order
    tracker = EpisodeTracker((R * envs, 1), env.gamma)
    collector = Collector(tenv, agent, frames_per_batch=R * envs * steps_per_batch, total_frames=-1,
                          device=tenv.device, auto_register_policy_transforms=False)   # as Trainer._phase
    try:
        for i, batch in enumerate(collector):
            tracker.update(batch)
            if int(tracker.counts().min()) >= 1:
                break
            if i + 1 >= max_batches:
                raise RuntimeError(f"first_episode_eval: some environment did not finish an episode in "
                                   f"{max_batches * steps_per_batch} steps")
    finally:
        collector.shutdown()
    J = torch.tensor([r[0] for r in tracker.returns], dtype=torch.float64).reshape(R, envs).mean(1)
    L = torch.tensor([n[0] for n in tracker.lengths], dtype=torch.float64).reshape(R, envs).mean(1)
    return {"epoch": int(state["epoch"]), "envs": envs, "J": J.tolist(), "L": L.tolist(),
            "J_mean": float(J.mean()), "J_std": float(J.std()) if R > 1 else 0.0,
            "L_mean": float(L.mean()), "L_std": float(L.std()) if R > 1 else 0.0}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir")
    p.add_argument("--envs", type=int, default=50)
    p.add_argument("--seed", type=int, default=12345)
    p.add_argument("--out", default=None, help="write the result as JSON here")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    res = first_episode_eval(a.run_dir, envs=a.envs, seed=a.seed)
    text = json.dumps(res, indent=1)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
