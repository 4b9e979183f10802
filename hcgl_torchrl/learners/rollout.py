"""Standalone use of the learners, without a control graph: :class:`EpisodeRunner` and
:class:`LinearReward`.

:class:`EpisodeRunner` runs one synchronous wave of episodes on a batched environment ``[R, E]``
(reset every env, step until each has finished one episode, or ``max_steps``), with a plain policy
``policy(x)`` or a stateful one (``carried() / begin_episode / act``, e.g.
:class:`~hcgl_torchrl.policies.BlackBoxPolicy`).  Two views of the same wave:

* :meth:`EpisodeRunner.run` gives the :class:`~hcgl_torchrl.induced.InducedData` a control block
  gives its learner (one decision per environment step, ``n_steps = 1``):
  ``learner.observe(runner.run())``;
* :meth:`EpisodeRunner.rollout` gives the wave as a TensorDict ``[R, E, T]`` in TorchRL's rollout
  layout (``observation``, ``action``, ``("next", ...)``) with a ``mask`` of the steps inside each
  env's episode: recorded trajectories (e.g. demonstrations for IRL).

A deterministic evaluation is a plain callable as the policy, e.g. ``EpisodeRunner(env, policy.mean)``.
``reward=`` replaces the environment's reward by a function of the transition (termination stays the
environment's), e.g. :class:`LinearReward`, ``r = phi(x)' w_r`` with per-run weights: an agent trained
on a reward recovered by IRL, one recovered reward per run.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict

from ..induced import InducedData

__all__ = ["EpisodeRunner", "LinearReward"]


class LinearReward:
    """``r = phi(x)' w_r``: a reward linear in state features, with its own weights per run.

    Args:
        features: ``phi``, a module ``[..., d] -> [..., K]``, or one with ``output == "index"``
            (:class:`~hcgl_torchrl.features.Tiles` with ``output="index"``: the active feature of each
            tiling, ``[..., n_tilings]``; then ``r = sum_j w_r[idx_j]``, a gather instead of a dense
            product).
        weights: ``[R, K]`` (or ``[K]``, the same for every run).
        on: ``"state"`` (``phi`` of the state before the transition, the IRL convention of
            :class:`irl.features.StateFeatures`) or ``"next"`` (of the state after it).

    ``reward(x, u, x_next)`` with ``x [R, E, d]`` gives ``[R, E, 1]`` in ``x``'s dtype.
    """

    def __init__(self, features, weights: torch.Tensor, on: str = "state"):
        if on not in ("state", "next"):
            raise ValueError(f"LinearReward: on must be 'state' or 'next', got {on!r}")
        w = torch.as_tensor(weights)
        if w.ndim == 1:
            w = w.unsqueeze(0)
        if w.ndim != 2:
            raise ValueError(f"LinearReward: weights must be [R, K] (or [K]), got shape {list(w.shape)}")
        K = getattr(features, "n_features", None)
        if isinstance(K, int) and w.shape[-1] != K:
            raise ValueError(f"LinearReward: weights have {w.shape[-1]} entries per run but the features "
                             f"give {K}; pass weights [R, {K}]")
        if not bool(torch.isfinite(w).all()):
            raise ValueError("LinearReward: weights must be finite (replace a failed reward, e.g. with "
                             "torch.nan_to_num, or leave its run out)")
        self.features, self.weights, self.on = features, w, on
        self.index = getattr(features, "output", None) == "index"

    def __call__(self, x, u, x_next):
        s = x if self.on == "state" else x_next
        R = s.shape[0]
        if self.weights.shape[0] not in (1, R):
            raise ValueError(f"LinearReward: weights are for {self.weights.shape[0]} runs, the batch has {R}")
        w = self.weights.to(s.dtype)
        if self.index:
            idx = self.features(s)                                          # [R, E, n_tilings]
            flat = idx.reshape(R if w.shape[0] > 1 else 1, -1)
            return w.gather(1, flat).view(idx.shape).sum(-1, keepdim=True)
        phi = self.features(s).to(s.dtype)                                  # [R, E, K]
        return (phi * w.view(w.shape[0], *([1] * (phi.ndim - 2)), -1)).sum(-1, keepdim=True)


class EpisodeRunner:
    """Roll out ``env`` with ``policy``; each :meth:`run` gives ``E`` complete episodes per run.

    Args:
        env: a TorchRL env with ``batch_size [R, E]`` and an ``observation`` entry.
        policy: ``policy(x) -> u`` or a stateful policy.
        block: the name written to ``InducedData.block`` (learners' error messages use it).
        max_steps: episode cut-off (``env.horizon`` by default); an episode cut there is truncated.
        gamma: discount of ``episodes["return"]`` (``env.gamma`` or 1).
        reward: ``reward(x, u, x_next) -> [R, E, 1]`` replacing the environment's reward (e.g.
            :class:`LinearReward`); ``None``: the environment's.
        seed: when given, the runner owns a generator seeded with it and reseeds the policy's
            ``generator`` from it at the start of every wave.  Each wave then draws from a fresh
            stream, so run ``r``'s exploration noise does not depend on how long the other runs'
            earlier episodes were (the draws of step ``t`` are one ``[R, E]`` tensor): runs stay
            independent replicas.  ``None``: the policy's generator runs on undisturbed.
    """

    def __init__(self, env, policy, block: str = "standalone", max_steps: int | None = None,
                 gamma: float | None = None, reward=None, seed: int | None = None):
        if len(env.batch_size) != 2:
            raise ValueError(f"EpisodeRunner needs an env with batch_size [R, E], got {list(env.batch_size)}")
        if reward is not None and not callable(reward):
            raise ValueError(f"EpisodeRunner: reward must be callable as reward(x, u, x_next), got {reward!r}")
        self.env, self.policy, self.block, self.reward = env, policy, block, reward
        self.max_steps = int(max_steps if max_steps is not None else env.horizon)
        if self.max_steps < 1:
            raise ValueError(f"EpisodeRunner: max_steps must be >= 1, got {self.max_steps}")
        self.gamma = float(gamma if gamma is not None else getattr(env, "gamma", 1.0))
        self.stateful = hasattr(policy, "act") and hasattr(policy, "begin_episode")
        self.generator = None
        if seed is not None:
            if not isinstance(getattr(policy, "generator", None), torch.Generator):
                raise ValueError(f"EpisodeRunner: seed= reseeds the policy's generator, but "
                                 f"{type(policy).__name__} has no torch.Generator attribute 'generator'; "
                                 f"leave seed=None (a deterministic or black-box policy needs none)")
            self.generator = torch.Generator().manual_seed(int(seed))
        self.n_waves = 0

    @torch.no_grad()
    def _wave(self):
        """Step every env until it has finished one episode: the recorded steps ``[R, E, T, ...]`` and
        the carried policy state ``[R, E, ...]`` (empty for a plain policy)."""
        env, B = self.env, tuple(self.env.batch_size)
        if self.generator is not None:
            self.policy.generator.manual_seed(int(torch.randint(0, 2 ** 62, (), generator=self.generator,
                                                                  device=self.generator.device)))
        td = env.reset()
        dtype, dev = td["observation"].dtype, td["observation"].device
        st = {}
        if self.stateful:
            st = {k: torch.full((*B, *c.shape), c.default, dtype=c.dtype or dtype, device=dev)
                  for k, c in self.policy.carried().items()}
            st = self.policy.begin_episode(st, torch.ones(*B, 1, dtype=torch.bool, device=dev))
        alive = torch.ones((*B, 1), dtype=torch.bool, device=dev)
        keys = ("x", "u", "r", "x2", "term", "trunc", "alive")
        rec = tuple([] for _ in keys)
        for _ in range(self.max_steps):
            # lean on purpose (it is the hot loop of every standalone learner): one env.step and one
            # env.step_mdp per step, plain appends, flags kept [R, E, 1] until the end
            x = td.get("observation")
            u = self.policy.act(x, st) if self.stateful else self.policy(x)
            td.set("action", u.to(dtype))
            td = env.step(td)
            nxt = td.get("next")
            x2 = nxt.get("observation")
            r = nxt.get("reward") if self.reward is None else self.reward(x, u, x2).to(dtype)
            for lst, v in zip(rec, (x, u, r, x2, nxt.get("terminated"), nxt.get("truncated"), alive)):
                lst.append(v)
            alive = alive & ~nxt.get("done")
            if not bool(alive.any()):
                break
            td = env.step_mdp(td)
        out = {k: torch.stack(v, len(B)) for k, v in zip(keys, rec)}
        for k in ("term", "trunc", "alive"):
            out[k] = out[k][..., 0]
        return out, st

    def run(self) -> InducedData:
        """One wave as a learner's induced data (module docstring)."""
        return self._induced(*self._wave())

    def rollout(self) -> TensorDict:
        """One wave as a TensorDict ``[R, E, T]`` (``T``: the longest episode): ``observation``,
        ``action`` (as the policy gave it; the env may clip it), ``("next", "observation" | "reward" |
        "terminated" | "truncated" | "done")`` (``reward`` as the learner sees it: ``reward=``'s when
        given; the flags are False outside the mask; an episode cut by ``max_steps`` is truncated),
        ``mask`` (the step lies inside the env's episode; steps after its end are padding) and,
        for a stateful policy, its carried state ``("policy", ...)`` (constant over ``T``)."""
        rec, st = self._wave()
        R, E, T = rec["alive"].shape
        m = rec["alive"]
        term, trunc = rec["term"] & m, rec["trunc"] & m
        if T == self.max_steps:                  # cut by max_steps before the env's own horizon
            trunc[..., -1] |= m[..., -1] & ~term[..., -1]
        out = TensorDict({
            "observation": rec["x"], "action": rec["u"], "mask": m,
            "next": {"observation": rec["x2"], "reward": rec["r"], "terminated": term.unsqueeze(-1),
                     "truncated": trunc.unsqueeze(-1), "done": (term | trunc).unsqueeze(-1)},
        }, batch_size=[R, E, T])
        if st:
            out["policy"] = TensorDict({k: v.unsqueeze(2).expand(R, E, T, *v.shape[2:]) for k, v in st.items()},
                                       batch_size=[R, E, T])
        self.n_waves += 1
        return out

    def _induced(self, rec, st) -> InducedData:
        R, E, T = rec["alive"].shape
        valid = rec["alive"]
        dev = valid.device
        done = rec["term"] | rec["trunc"]
        cut = torch.zeros_like(done)
        cut[..., -1] = True
        last = valid & (done | cut)
        trunc = rec["trunc"] | (cut & ~done)
        if bool(valid.all()):                                        # (r, e, t), C order
            ar = lambda n: torch.arange(n, device=dev)  # noqa: E731
            idx = torch.stack(torch.meshgrid(ar(R), ar(E), ar(T), indexing="ij"), -1).reshape(-1, 3)
            sel = lambda v: v.reshape(R * E * T, *v.shape[3:])  # noqa: E731
        else:
            idx = valid.nonzero()
            sel = lambda v: v[valid]  # noqa: E731
        M = idx.shape[0]
        bidx = idx[:, :2]
        ep_id = torch.full((M,), self.n_waves, dtype=torch.long, device=dev)
        trans = {
            "batch_index": bidx, "run": bidx[:, 0], "t": idx[:, 2],
            "state": sel(rec["x"]), "action": sel(rec["u"]), "reward": sel(rec["r"]),
            "next_state": sel(rec["x2"]), "local_terminal": torch.zeros(M, dtype=torch.bool, device=dev),
            "terminated": sel(rec["term"]), "truncated": sel(trunc), "last": sel(last),
            "n_steps": torch.ones(M, dtype=torch.long, device=dev), "episode": ep_id, "step": idx[:, 2],
        }
        if st:
            trans["policy"] = TensorDict({k: v[bidx[:, 0], bidx[:, 1]] for k, v in st.items()}, batch_size=[M])
        disc = self.gamma ** torch.arange(T, dtype=rec["r"].dtype, device=dev)
        ret = (rec["r"][..., 0] * disc * valid).sum(-1).reshape(-1)
        eb = torch.stack(torch.meshgrid(torch.arange(R, device=dev), torch.arange(E, device=dev), indexing="ij"),
                         -1).reshape(-1, 2)
        lf = last.float().argmax(-1).reshape(-1)                     # index of each episode's last step
        flat = lambda v: v.reshape(R * E, T).gather(1, lf.unsqueeze(-1))[:, 0]  # noqa: E731
        episodes = TensorDict({
            "batch_index": eb, "run": eb[:, 0],
            "episode": torch.full((R * E,), self.n_waves, dtype=torch.long, device=dev),
            "return": ret, "length": valid.sum(-1).reshape(-1), "terminated": flat(rec["term"]),
            "truncated": flat(trunc), "local_terminal": torch.zeros(R * E, dtype=torch.bool, device=dev),
        }, batch_size=[R * E])
        self.n_waves += 1
        return InducedData(self.block, TensorDict(trans, batch_size=[M]), episodes)
