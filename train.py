"""Every experiment: ``python train.py +exp=<name> [overrides]`` (Hydra; see conf/config.yaml).

Outputs go to Hydra's run directory (``outputs/<exp>/<timestamp>/``): ``metrics.csv`` (run, epoch,
J, L, learner statistics), ``summary.json``, ``J.png`` / ``L.png``, ``graph.mmd`` / ``graph.dot``,
``checkpoints/``, ``transitions/`` (the last evaluation epoch as a TensorDict replay buffer) and the
TorchRL logger's files under ``logs/``.  ``resume=<run dir>`` continues a run from its last
checkpoint in that directory; the result equals an uninterrupted run with the same seed.
"""
from __future__ import annotations

import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from hcgl_torchrl.runtime.outputs import RunDir
from hcgl_torchrl.runtime.trainer import Trainer


def check_config(cfg: DictConfig) -> None:
    """One-line errors naming the key and the allowed values."""
    def need(key, ok, allowed):
        val = OmegaConf.select(cfg, key)
        if not ok(val):
            raise ValueError(f"config key `{key}` = {val!r} is not allowed: expected {allowed}")

    is_int = lambda v: isinstance(v, int) and not isinstance(v, bool)  # noqa: E731
    need("runs", lambda v: is_int(v) and v > 0, "a positive int (the number of runs R)")
    need("envs_per_run", lambda v: is_int(v) and v > 0, "a positive int (environments per run E)")
    need("seed", is_int, "an int")
    need("threads", lambda v: is_int(v) and v > 0, "a positive int")
    need("trainer.epochs", lambda v: is_int(v) and v >= 0, "an int >= 0")
    need("trainer.train_episodes", lambda v: is_int(v) and v >= 0, "an int >= 0")
    need("trainer.eval_episodes", lambda v: is_int(v) and v > 0, "a positive int")
    need("trainer.steps_per_batch", lambda v: is_int(v) and v > 0, "a positive int")
    need("trainer.synchronous", lambda v: v is None or isinstance(v, bool), "true or false")  # None: a run dir from before it
    need("dtype", lambda v: v in (None, "float32", "float64"), "null, float32 or float64")
    need("logger.backend", lambda v: v in ("csv", "wandb"), "csv or wandb (logger=csv|wandb)")


def make_logger(cfg: DictConfig, run_dir: Path):
    from torchrl.record.loggers import CSVLogger

    if cfg.logger.backend == "csv":
        return CSVLogger(exp_name=cfg.exp, log_dir=str(run_dir / "logs"))
    import os

    from torchrl.record.loggers import WandbLogger

    if cfg.logger.get("offline", True):
        os.environ.setdefault("WANDB_MODE", "offline")
    return WandbLogger(exp_name=cfg.exp, project=cfg.logger.project, offline=cfg.logger.get("offline", True),
                       save_dir=str(run_dir))


def build(cfg: DictConfig):
    dtype = {None: None, "float32": torch.float32, "float64": torch.float64}[cfg.dtype]
    env_kwargs = {"dtype": dtype} if dtype is not None else {}
    env = instantiate(cfg.env, batch_size=[cfg.runs, cfg.envs_per_run], seed=cfg.seed, **env_kwargs)
    graph = instantiate(cfg.agent, runs=cfg.runs, seed=cfg.seed + 1, _convert_="all")
    return env, graph.compile(env=env)


def summary(cfg, history, env_steps, wall_s, cpu_s) -> dict:
    """``summary.json``: the final epoch, the J curve, wall and CPU seconds (this process's, summed
    over resumed segments; CPU below wall means the run shared its cores), env steps and their rate."""
    last = history[-1]
    return {
        "exp": cfg.exp, "runs": int(cfg.runs), "epochs": int(last.epoch),
        "final": {"J_mean": float(last.J.mean()), "J_std": float(last.J.std(unbiased=len(last.J) > 1)),
                  "L_mean": float(last.L.mean()), "L_std": float(last.L.std(unbiased=len(last.L) > 1))},
        "curve_J_mean": [round(float(h.J.mean()), 4) for h in history],
        "wall_s": round(wall_s, 2), "cpu_s": round(cpu_s, 2), "env_steps": int(env_steps),
        "env_steps_per_s": round(env_steps / max(wall_s, 1e-9), 1),
    }


def run(cfg: DictConfig, run_dir: Path) -> dict:
    """Run (or, with ``resume``, continue) one experiment into ``run_dir``; returns the summary."""
    if "irl" in cfg:  # IRL experiments (conf/exp/irl_*.yaml) run offline in irl/, see docs/irl.md
        from irl.experiments import run as run_irl

        return run_irl(cfg, run_dir)
    check_config(cfg)
    if cfg.resume:
        state = RunDir.load_checkpoint(cfg.resume)   # clear error if there is none
        run_dir = Path(cfg.resume)
        resume = cfg.resume
        cfg = OmegaConf.load(run_dir / "config.yaml")  # a resumed run is the same experiment
        cfg.resume = resume
        torch.set_num_threads(cfg.threads)
        env, agent, history = state["env"], state["agent"], state["history"]
        env_steps, wall_prev = state["env_steps"], state["wall_s"]
        cpu_prev = state.get("cpu_s", 0.0)   # checkpoints before 2026-12-17 did not record it
    else:
        torch.set_num_threads(cfg.threads)
        env, agent = build(cfg)
        history, env_steps, wall_prev, cpu_prev = [], 0, 0.0, 0.0
    out = RunDir(run_dir)
    if not cfg.resume:
        out.write_text("config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    out.write_text("graph.mmd", agent.to_mermaid())
    out.write_text("graph.dot", agent.to_dot())
    out.write_text("graph.txt", agent.describe() + "\n")
    trainer = Trainer(env, agent, train_episodes=cfg.trainer.train_episodes, eval_episodes=cfg.trainer.eval_episodes,
                      steps_per_batch=cfg.trainer.steps_per_batch,
                      max_batches_per_phase=cfg.trainer.max_batches_per_phase,
                      synchronous=bool(cfg.trainer.get("synchronous") or False),
                      freeze=OmegaConf.to_container(cfg.trainer.freeze) if cfg.trainer.get("freeze") else None)
    trainer.env_steps = env_steps
    logger = make_logger(cfg, run_dir)
    t0, c0 = time.perf_counter(), time.process_time()
    epochs = cfg.trainer.epochs
    start = history[-1].epoch + 1 if history else 0
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=epochs + 1, initial=start, desc=cfg.exp, unit="epoch")
    for epoch in range(start, epochs + 1):
        keep = cfg.trainer.save_transitions and epoch == epochs
        res = trainer.evaluate(0, keep_batches=keep) if epoch == 0 else trainer.train_epoch(epoch, keep_batches=keep)
        history.append(res)
        logger.log_scalar("J_mean", float(res.J.mean()), step=epoch)
        logger.log_scalar("L_mean", float(res.L.mean()), step=epoch)
        for blk, stats in res.learner_stats.items():
            for k, v in stats.items():
                logger.log_scalar(f"{blk}/{k}", float(torch.as_tensor(v).mean()), step=epoch)
        out.write_metrics(history)
        wall, cpu = wall_prev + time.perf_counter() - t0, cpu_prev + time.process_time() - c0
        out.save_checkpoint({"epoch": epoch, "history": history, "env": env, "agent": agent,
                             "env_steps": trainer.env_steps, "wall_s": wall, "cpu_s": cpu})
        if bar is not None:
            bar.update(1)
            bar.set_postfix(J=f"{float(res.J.mean()):.2f}", L=f"{float(res.L.mean()):.1f}")
    if bar is not None:
        bar.close()
    if cfg.trainer.save_transitions and trainer.last_eval_batches:
        out.save_transitions(trainer.last_eval_batches)
    wall, cpu = wall_prev + time.perf_counter() - t0, cpu_prev + time.process_time() - c0
    s = summary(cfg, history, trainer.env_steps, wall, cpu)
    out.write_summary(s)
    out.plot_curves(history, title=cfg.exp)
    return s


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> float:
    s = run(cfg, Path(HydraConfig.get().runtime.output_dir))
    if "irl" in cfg:
        from irl.experiments import report

        print(report(s))
        return None
    print(f"{s['exp']}: final J {s['final']['J_mean']:.2f} +- {s['final']['J_std']:.2f}, L {s['final']['L_mean']:.1f}"
          f"  ({s['wall_s']:.0f} s, {s['env_steps_per_s']:,.0f} env steps/s)")
    return s["final"]["J_mean"]


if __name__ == "__main__":
    main()
