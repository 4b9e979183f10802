"""Where the prey-predator evaluation episodes that never end *start*, against all episodes.

    python docs/figures/prey_stuck_starts.py RUN_DIR --epoch 50 [--episodes 500]

Runs one evaluation phase of the checkpoint (as ``python -m hcgl_torchrl.runtime.evaluate``: the
checkpoint's environment and draws, learning off), keeps its batches, and splits every episode that
starts and ends inside the phase by its start state.  The regions: the pocket between the segment
(1, 3.48)-(5, 3.48) and the top border (x > 1, y > 3.48), the inside of the chain's U (-3 < x <
-1.48, -1.5 < y < 1.25), and no line of sight between the two robots.  Prints, for all episodes and
for those truncated at the horizon, the count, the share of each start region and the mean start
distance.  Used by docs/prey_predator.md, "Why the predator does not finish".
"""
from __future__ import annotations

import argparse

import torch

from hcgl_torchrl.train import restore
from hcgl_torchrl.runtime.trainer import Trainer


def episode_starts(batches) -> tuple[torch.Tensor, torch.Tensor]:
    """Start states ``[n, 6]`` and truncation flags ``[n]`` of the episodes that start and end
    within ``batches`` (``[R, E, T]`` each, in time order)."""
    obs = torch.cat([b.get("observation") for b in batches], dim=2)
    t = torch.cat([b.get("t") for b in batches], dim=2)[..., 0]
    done = torch.cat([b.get(("next", "done")) for b in batches], dim=2)[..., 0]
    trunc = torch.cat([b.get(("next", "truncated")) for b in batches], dim=2)[..., 0]
    R, E, T = done.shape
    starts, truncated = [], []
    for r in range(R):
        for e in range(E):
            begin = (t[r, e] == 0).nonzero().flatten().tolist()
            ends = done[r, e].nonzero().flatten()
            for k in begin:
                later = ends[ends >= k]
                if len(later):
                    starts.append(obs[r, e, k])
                    truncated.append(bool(trunc[r, e, int(later[0])]))
    return torch.stack(starts), torch.tensor(truncated)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir")
    ap.add_argument("--epoch", type=int, default=None)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--steps-per-batch", type=int, default=22)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    state = restore(a.run_dir, a.epoch)   # env and agent rebuilt from the run's config.yaml
    env = state["env"]
    trainer = Trainer(env, state["agent"], train_episodes=0, eval_episodes=a.episodes,
                      steps_per_batch=a.steps_per_batch)
    trainer.evaluate(int(state["epoch"]), keep_batches=True)
    s, trunc = episode_starts(trainer.last_eval_batches)

    def region(x, y):
        return {"pocket": (x > 1) & (y > 3.48), "U": (x > -3) & (x < -1.48) & (y > -1.5) & (y < 1.25)}

    prey, pred = region(s[:, 3], s[:, 4]), region(s[:, 0], s[:, 1])
    blind = ~env.line_of_sight(s)
    dist = env.distance(s)
    print("episodes        n     prey in pocket  prey in U  predator in pocket  predator in U  "
          "no line of sight  start distance")
    for name, m in (("all", torch.ones_like(trunc)), ("at the horizon", trunc)):
        share = lambda c: 100 * float((c & m).sum()) / max(int(m.sum()), 1)  # noqa: E731
        print(f"{name:14s}  {int(m.sum()):5d}  {share(prey['pocket']):13.1f}%  {share(prey['U']):8.1f}%  "
              f"{share(pred['pocket']):17.1f}%  {share(pred['U']):12.1f}%  {share(blind):15.1f}%  "
              f"{float(dist[m].mean()):10.2f} m")


if __name__ == "__main__":
    main()
