"""Shared test helpers: hand-built induced transitions and a small chain SMDP with known Q*."""
import torch
from tensordict import TensorDict

from hcgl_torchrl.induced import InducedData


def transitions(state, action, reward, next_state, n_steps=None, terminated=None, truncated=None,
                local_terminal=None, run=None, env=None, t=None, last=None) -> TensorDict:
    """Flat induced transitions [M] with the keys of :mod:`hcgl_torchrl.induced`."""
    state = torch.as_tensor(state, dtype=torch.float32)
    M = state.shape[0]
    z = lambda v, dt=torch.bool: torch.zeros(M, dtype=dt) if v is None else torch.as_tensor(v, dtype=dt)  # noqa: E731
    run, env = z(run, torch.long), z(env, torch.long)
    term, trunc, local = z(terminated), z(truncated), z(local_terminal)
    return TensorDict({
        "batch_index": torch.stack([run, env], -1), "run": run,
        "t": torch.arange(M) if t is None else torch.as_tensor(t, dtype=torch.long),
        "state": state, "action": torch.as_tensor(action, dtype=torch.float32).reshape(M, 1),
        "reward": torch.as_tensor(reward, dtype=torch.float32).reshape(M, 1),
        "next_state": torch.as_tensor(next_state, dtype=torch.float32),
        "local_terminal": local, "terminated": term, "truncated": trunc,
        "last": (term | trunc | local) if last is None else torch.as_tensor(last, dtype=torch.bool),
        "n_steps": torch.ones(M, dtype=torch.long) if n_steps is None else torch.as_tensor(n_steps, dtype=torch.long),
        "episode": torch.zeros(M, dtype=torch.long), "step": torch.zeros(M, dtype=torch.long),
    }, [M])


def induced(tr: TensorDict, episode_runs=()) -> InducedData:
    ep = TensorDict({"run": torch.as_tensor(list(episode_runs), dtype=torch.long)}, [len(episode_runs)])
    return InducedData("C", tr, ep)


class ChainSMDP:
    """States 0..4 (4 absorbing).  Action 0: one step right, N = 1, reward -1.  Action 1: two states
    right (capped at 4), N = 3 environment steps, reward -2.5.  Arriving at 4 adds +10."""

    n_states, n_actions, goal = 5, 2, 4
    moves, durations, costs = (1, 2), (1, 3), (-1.0, -2.5)

    def step(self, s: torch.Tensor, a: torch.Tensor):
        move = torch.tensor(self.moves)[a]
        s2 = (s + move).clamp(max=self.goal)
        r = torch.tensor(self.costs)[a] + 10.0 * (s2 == self.goal)
        return s2, r, torch.tensor(self.durations)[a], s2 == self.goal

    def q_star(self, gamma: float, smdp: bool = True, iters: int = 200) -> torch.Tensor:
        """Value iteration (independent of the learners): Q(s,a) = r + [s' not goal] g^N max Q(s')."""
        s = torch.arange(self.n_states).repeat_interleave(self.n_actions)
        a = torch.arange(self.n_actions).repeat(self.n_states)
        s2, r, n, term = self.step(s, a)
        disc = gamma ** n.double() if smdp else torch.full_like(r, gamma, dtype=torch.float64)
        q = torch.zeros(self.n_states, self.n_actions, dtype=torch.float64)
        for _ in range(iters):
            q = (r.double() + (~term) * disc * q.max(-1).values[s2]).reshape(self.n_states, self.n_actions)
            q[self.goal] = 0.0
        return q[: self.goal]


def chain_episodes(env: ChainSMDP, R: int, E: int, T: int, horizon: int = 3, seed: int = 0) -> TensorDict:
    """Decisions of a uniformly random behaviour on ``R x E`` chains, episodes restarting at state 0,
    truncated after ``horizon`` decisions: flat induced transitions with one-hot states, in (time, env)
    order."""
    g = torch.Generator().manual_seed(seed)
    s = torch.zeros(R, E, dtype=torch.long)
    k = torch.zeros(R, E, dtype=torch.long)
    eye = torch.eye(env.n_states)
    rows = []
    run = torch.arange(R).unsqueeze(1).expand(R, E)
    envi = torch.arange(E).unsqueeze(0).expand(R, E)
    for t in range(T):
        a = torch.randint(0, env.n_actions, (R, E), generator=g)
        s2, r, n, term = env.step(s, a)
        k = k + 1
        trunc = (k >= horizon) & ~term
        rows.append(dict(state=eye[s], action=a.float(), reward=r, next_state=eye[s2], n_steps=n, terminated=term,
                         truncated=trunc, run=run, env=envi, t=torch.full((R, E), t)))
        end = term | trunc
        s = torch.where(end, torch.zeros_like(s2), s2)
        k = torch.where(end, torch.zeros_like(k), k)
    cat = {key: torch.stack([row[key] for row in rows]).flatten(0, 2) for key in rows[0]}
    return transitions(cat["state"], cat["action"], cat["reward"], cat["next_state"], n_steps=cat["n_steps"],
                       terminated=cat["terminated"], truncated=cat["truncated"], run=cat["run"], env=cat["env"],
                       t=cat["t"])
