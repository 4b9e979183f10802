"""Standalone use of the learners, without a control graph: :class:`EpisodeRunner`.

It runs one synchronous wave of episodes on a batched environment ``[R, E]`` (reset every env,
step until each has finished one episode, or ``max_steps``), with a plain policy ``policy(x)`` or a
stateful one (``carried() / begin_episode / act``, e.g. :class:`~hcgl_torchrl.policies.BlackBoxPolicy`),
and returns the same :class:`~hcgl_torchrl.induced.InducedData` a control block gives its learner
(one decision per environment step, ``n_steps = 1``): ``learner.observe(runner.run())``.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from ..induced import InducedData

__all__ = ["EpisodeRunner"]


class EpisodeRunner:
    """Roll out ``env`` with ``policy``; each :meth:`run` gives ``E`` complete episodes per run.

    Args:
        env: a TorchRL env with ``batch_size [R, E]`` and an ``observation`` entry.
        policy: ``policy(x) -> u`` or a stateful policy.
        block: the name written to ``InducedData.block`` (learners' error messages use it).
        max_steps: episode cut-off (``env.horizon`` by default); an episode cut there is truncated.
        gamma: discount of ``episodes["return"]`` (``env.gamma`` or 1).
    """

    def __init__(self, env, policy, block: str = "standalone", max_steps: int | None = None,
                 gamma: float | None = None):
        if len(env.batch_size) != 2:
            raise ValueError(f"EpisodeRunner needs an env with batch_size [R, E], got {list(env.batch_size)}")
        self.env, self.policy, self.block = env, policy, block
        self.max_steps = int(max_steps if max_steps is not None else env.horizon)
        self.gamma = float(gamma if gamma is not None else getattr(env, "gamma", 1.0))
        self.stateful = hasattr(policy, "act") and hasattr(policy, "begin_episode")
        self.n_waves = 0

    @torch.no_grad()
    def run(self) -> InducedData:
        env, B = self.env, tuple(self.env.batch_size)
        td = env.reset()
        dtype = td["observation"].dtype
        st = {}
        if self.stateful:
            st = {k: torch.full((*B, *c.shape), c.default, dtype=c.dtype or dtype)
                  for k, c in self.policy.carried().items()}
            st = self.policy.begin_episode(st, torch.ones(*B, 1, dtype=torch.bool))
        alive = torch.ones(B, dtype=torch.bool)
        rec = {k: [] for k in ("x", "u", "r", "x2", "term", "trunc", "alive")}
        for _ in range(self.max_steps):
            x = td["observation"]
            u = self.policy.act(x, st) if self.stateful else self.policy(x)
            td["action"] = u.to(dtype)
            td = env.step(td)
            nxt = td["next"]
            for k, v in (("x", x), ("u", u), ("r", nxt["reward"]), ("x2", nxt["observation"]),
                         ("term", nxt["terminated"][..., 0]), ("trunc", nxt["truncated"][..., 0]),
                         ("alive", alive)):
                rec[k].append(v)
            alive = alive & ~nxt["done"][..., 0]
            if not bool(alive.any()):
                break
            td = step_mdp(td)
        return self._induced({k: torch.stack(v, len(B)) for k, v in rec.items()}, st)

    def _induced(self, rec, st) -> InducedData:
        R, E, T = rec["alive"].shape
        valid = rec["alive"]
        done = rec["term"] | rec["trunc"]
        cut = torch.zeros_like(done)
        cut[..., -1] = True
        last = valid & (done | cut)
        trunc = rec["trunc"] | (cut & ~done)
        if bool(valid.all()):                                        # (r, e, t), C order
            idx = torch.stack(torch.meshgrid(torch.arange(R), torch.arange(E), torch.arange(T),
                                             indexing="ij"), -1).reshape(-1, 3)
            sel = lambda v: v.reshape(R * E * T, *v.shape[3:])  # noqa: E731
        else:
            idx = valid.nonzero()
            sel = lambda v: v[valid]  # noqa: E731
        M = idx.shape[0]
        bidx = idx[:, :2]
        ep_id = torch.full((M,), self.n_waves, dtype=torch.long)
        trans = {
            "batch_index": bidx, "run": bidx[:, 0], "t": idx[:, 2],
            "state": sel(rec["x"]), "action": sel(rec["u"]), "reward": sel(rec["r"]),
            "next_state": sel(rec["x2"]), "local_terminal": torch.zeros(M, dtype=torch.bool),
            "terminated": sel(rec["term"]), "truncated": sel(trunc), "last": sel(last),
            "n_steps": torch.ones(M, dtype=torch.long), "episode": ep_id, "step": idx[:, 2],
        }
        if st:
            trans["policy"] = TensorDict({k: v[bidx[:, 0], bidx[:, 1]] for k, v in st.items()}, batch_size=[M])
        disc = self.gamma ** torch.arange(T, dtype=rec["r"].dtype)
        ret = (rec["r"][..., 0] * disc * valid).sum(-1).reshape(-1)
        eb = torch.stack(torch.meshgrid(torch.arange(R), torch.arange(E), indexing="ij"), -1).reshape(-1, 2)
        lf = last.float().argmax(-1).reshape(-1)                     # index of each episode's last step
        flat = lambda v: v.reshape(R * E, T).gather(1, lf.unsqueeze(-1))[:, 0]  # noqa: E731
        episodes = TensorDict({
            "batch_index": eb, "run": eb[:, 0], "episode": torch.full((R * E,), self.n_waves, dtype=torch.long),
            "return": ret, "length": valid.sum(-1).reshape(-1), "terminated": flat(rec["term"]),
            "truncated": flat(trunc), "local_terminal": torch.zeros(R * E, dtype=torch.bool),
        }, batch_size=[R * E])
        self.n_waves += 1
        return InducedData(self.block, TensorDict(trans, batch_size=[M]), episodes)
