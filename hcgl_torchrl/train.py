"""Every experiment, from the repository or from a project folder of your own (docs/train.md).

    python train.py +exp=<name> [overrides]                                # in the repository
    python -m hcgl_torchrl.train --config-dir ./conf +exp=<name> [overrides]  # in your folder
    hcgl-train --config-dir ./conf +exp=<name> [overrides]                 # the same, console script

Hydra composes the repository's ``conf/config.yaml`` (every key has a comment) with
``conf/exp/<name>.yaml``; ``--config-dir`` adds a folder of your own whose groups (``exp/``,
``env/``, ``agent/``...) are searched too, and the current folder is on ``sys.path`` so that
``_target_: mymodule.make_env`` imports your module.

The env contract (:func:`make_env`): ``cfg.env`` is called as ``factory(batch_size=[runs,
envs_per_run], seed=seed[, dtype=...][, device=...], **its keys)`` and returns a TorchRL ``EnvBase`` of batch size
``[runs, envs_per_run]`` (or ``[runs * envs_per_run]``, or ``[]`` when both are 1, where the
graph's run mapping takes them); J's discount is ``cfg.gamma`` or else the env's ``gamma``
attribute. ``cfg.agent`` is called as ``factory(runs=runs, seed=seed + 1, **its keys)`` and returns
a ``ControlGraph``. Each breach stops with a one-line error before the training starts.

Outputs go to Hydra's run directory (``outputs/<name>/<timestamp>_seed<seed>_<pid>/``: the seed and
the process id keep runs started in the same second apart; a fresh run refuses a directory that
already holds a run): ``metrics.csv`` (run, epoch,
J, L, learner statistics), ``summary.json``, ``J.png`` / ``L.png``, ``graph.mmd`` / ``graph.dot``,
``checkpoints/``, ``transitions/`` (the last evaluation epoch as a TensorDict replay buffer) and the
TorchRL logger's files under ``logs/``.  ``resume=<run dir>`` continues a run from its last
checkpoint in that directory; the result equals an uninterrupted run with the same seed, and
outputs the interrupted run had not finished (``transitions/``) are completed.
"""
from __future__ import annotations

import dataclasses
import inspect
import os
import sys
import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, ListConfig, OmegaConf

import hcgl_torchrl.config.store  # noqa: F401  (the settings dataclasses in Hydra's ConfigStore)
from hcgl_torchrl.config import ConfigError
from hcgl_torchrl.config.cli import precheck
from hcgl_torchrl.config.validation import validate
from hcgl_torchrl.runtime.contract import (_check_observation_keys, _factory, _gamma, _instantiate, env_gamma,
                                           make_env, observation_key)
from hcgl_torchrl.runtime.checkpoint import RUNTIME_KEYS, CheckpointError, config_diff, config_hash
from hcgl_torchrl.runtime.outputs import RunDir
from hcgl_torchrl.runtime.shards import job_config, shard_of
from hcgl_torchrl.runtime.state import StateMismatchError, load_state, state_of
from hcgl_torchrl.runtime.trainer import EpochResult, Trainer

#: The repository's ``conf/`` (next to the package in a checkout, as ``pip install -e .`` leaves it).
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"

#: Resolver of ``hydra.run.dir`` in ``conf/config.yaml``: this process's id, so that two runs started
#: in the same second (same timestamp, same seed) never share a directory.
OmegaConf.register_new_resolver("hcgl_pid", lambda: os.getpid(), replace=True, use_cache=True)

#: The W&B run id of a run directory, read by ``resume=`` to continue the same W&B run.
WANDB_ID = "wandb_id.txt"

__all__ = ["CONF_DIR", "WANDB_ID", "check_config", "check_fresh_run_dir", "learner_scalars", "observation_key",
           "env_gamma", "make_env", "build", "restore", "check_resume_overrides", "checkpoint_content", "run", "main", "cli"]


def check_config(cfg: DictConfig) -> None:
    """:func:`hcgl_torchrl.config.validate`: one-line :class:`~hcgl_torchrl.config.ConfigError` naming the
    first unknown, wrongly typed or out-of-range key and what is allowed (docs/train.md, "Config keys
    and their checks")."""
    validate(cfg)


def build(cfg: DictConfig):
    """The env and the compiled agent of ``cfg``; every contract check runs before the agent is built.
    A sharded ``cfg`` builds its job's runs and seed (:func:`~hcgl_torchrl.runtime.shards.job_config`)."""
    cfg = job_config(cfg)
    env = make_env(cfg)
    _gamma(cfg, env)
    okey = observation_key(cfg.get("observation_key", "observation"))
    _check_observation_keys(env, okey)
    target, call = _factory(cfg, "agent", {"runs": cfg.runs, "seed": cfg.seed + 1})
    graph = _instantiate(cfg, "agent", target, call, runs=cfg.runs, seed=cfg.seed + 1, _convert_="all")
    if not callable(getattr(graph, "compile", None)):
        raise ValueError(f"agent factory `{target}` returned a {type(graph).__name__}, not a ControlGraph")
    kw = {"observation_key": okey}
    if "runs" in inspect.signature(graph.compile).parameters:   # the graph maps runs onto the env itself
        kw["runs"] = cfg.runs
    return env, graph.compile(env=env, **kw).to(cfg.get("device", "cpu"))   # docs/device.md


def make_logger(cfg: DictConfig, run_dir: Path):
    """The TorchRL logger of ``cfg.logger.backend``.  For W&B, the resolved config is logged as the
    run's hyperparameters and the run id is kept in ``<run dir>/wandb_id.txt``: a resumed run passes
    it to ``wandb.init`` (``id=``, ``resume="allow"``) and continues the same W&B run."""
    from torchrl.record.loggers import CSVLogger

    if cfg.logger.backend == "csv":
        return CSVLogger(exp_name=cfg.name, log_dir=str(run_dir / "logs"))
    from torchrl.record.loggers import WandbLogger

    if cfg.logger.get("offline", True):
        os.environ.setdefault("WANDB_MODE", "offline")
    id_file = Path(run_dir) / WANDB_ID
    run_id = id_file.read_text().strip() if id_file.is_file() else None
    logger = WandbLogger(exp_name=cfg.name, project=cfg.logger.project, offline=cfg.logger.get("offline", True),
                         save_dir=str(run_dir), id=run_id, resume="allow")
    if run_id is None:
        RunDir(run_dir).write_text(WANDB_ID, logger.experiment.id + "\n")
    logger.log_hparams(OmegaConf.to_container(cfg, resolve=True))
    return logger


def learner_scalars(learner_stats: dict) -> dict[str, float]:
    """``{"<block>/<stat>": mean over runs}`` of an epoch's learner statistics, as the logger gets them.
    A run whose learner did not update this epoch reports NaN: the mean is over the runs that did
    (``nanmean``), NaN only when none did."""
    return {f"{blk}/{k}": float(torch.as_tensor(v, dtype=torch.float64).nanmean())
            for blk, stats in learner_stats.items() for k, v in stats.items()}


def check_fresh_run_dir(run_dir: Path) -> None:
    """A fresh run (no ``resume=``) never writes into a directory that already holds a run (its
    ``config.yaml``, ``checkpoints/`` or ``metrics.csv``): one-line error naming the directory and
    the two fixes.  Hydra's own ``.hydra/`` and log files do not count."""
    used = [n for n in ("config.yaml", "checkpoints", "metrics.csv") if (Path(run_dir) / n).exists()]
    if used:
        raise ConfigError("hydra.run.dir", f"run directory {run_dir} already holds a run ({', '.join(used)}); continue it with "
                         f"resume={run_dir}, or start a fresh run elsewhere with hydra.run.dir=<new dir>")


def checkpoint_content(cfg, epoch, history, env, agent, env_steps, wall_s, cpu_s, eval_batches=None) -> dict:
    """What ``checkpoints/epoch_NNNN.pt`` holds (:mod:`~hcgl_torchrl.runtime.checkpoint`): data only,
    env and agent as their state, rebuilt from ``config`` on resume."""
    config = OmegaConf.to_container(cfg, resolve=True)
    return {"epoch": int(epoch), "config": config, "config_hash": config_hash(config),
            "history": [dataclasses.asdict(h) for h in history], "env_steps": int(env_steps),
            "wall_s": float(wall_s), "cpu_s": float(cpu_s), "state": state_of({"env": env, "agent": agent}),
            "eval_batches": state_of(list(eval_batches or []))}


def _run_config(run_dir: Path) -> DictConfig:
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise CheckpointError(f"resume={run_dir}: no {path}; give the run directory of an earlier train.py run "
                              f"(it holds config.yaml and checkpoints/last.pt)")
    cfg = OmegaConf.load(path)
    try:                          # read from disk: checked as a composed config is
        validate(cfg)
    except ConfigError as e:
        raise ConfigError(e.key, f"resume={run_dir}: {path}: {e}") from None
    return cfg


def restore(run_dir, epoch: int | None = None, cfg: DictConfig | None = None) -> dict:
    """Config, env, agent, history and counters of ``run_dir``'s checkpoint of ``epoch`` (``None``: the last),
    rebuilt from the run's ``config.yaml`` (or ``cfg``) and loaded with the checkpoint's state.
    Refuses (:class:`CheckpointError`) a checkpoint whose config is not the run's, naming the keys
    that differ, or whose state does not fit the rebuilt objects."""
    run_dir = Path(run_dir)
    cfg = _run_config(run_dir) if cfg is None else cfg
    try:
        content = RunDir.load_checkpoint(run_dir, epoch, map_location=cfg.get("device", "cpu"))
    except CheckpointError as err:
        raise CheckpointError(f"resume={run_dir}: {err}") from None
    name = run_dir / "checkpoints" / ("last.pt" if epoch is None else f"epoch_{epoch:04d}.pt")
    mine = OmegaConf.to_container(cfg, resolve=True)
    if content["config_hash"] != config_hash(mine) or content["config_hash"] != config_hash(content["config"]):
        diff = config_diff(content["config"], mine)
        raise CheckpointError(f"resume={run_dir}: {name} was written by another experiment than the run's "
                              f"config.yaml ({'; '.join(diff[:4]) or 'its config hash differs'}"
                              f"{' ...' if len(diff) > 4 else ''}; checkpoint vs run): resume the run directory it "
                              f"was written in")
    env, agent = build(cfg)
    try:
        load_state({"env": env, "agent": agent}, content["state"])
    except StateMismatchError as err:
        raise CheckpointError(f"resume={run_dir}: the state in {name} does not fit the env and agent built from "
                              f"config.yaml ({err}); the code of a component changed since the checkpoint was "
                              f"written: resume with that version, or start a fresh run") from None
    return {"epoch": content["epoch"], "cfg": cfg, "env": env, "agent": agent,
            "history": [EpochResult(**h) for h in content["history"]], "env_steps": content["env_steps"],
            "wall_s": content["wall_s"], "cpu_s": content["cpu_s"],
            "eval_batches": load_state(None, content["eval_batches"])}


def _given(overrides, key: str) -> bool:
    return any(o.lstrip("+~").split("=", 1)[0] == key for o in overrides or [])


def check_resume_overrides(overrides: list[str], cfg: DictConfig, run_cfg: DictConfig, run_dir) -> None:
    """``resume=`` continues a run as its ``config.yaml`` says: an override that would change it is
    refused, naming it (one that repeats the run's value passes); ``threads``, ``progress``,
    ``device`` and ``resume_epoch`` are how the segment runs and apply; ``hydra.*`` keys are Hydra's own."""
    plain = lambda v: OmegaConf.to_container(v, resolve=True) if isinstance(v, (DictConfig, ListConfig)) else v  # noqa: E731
    for o in overrides:
        key = o.lstrip("+~").split("=", 1)[0]
        if key in RUNTIME_KEYS or key.startswith("hydra.") or key == "hydra":
            continue
        new, old = plain(OmegaConf.select(cfg, key)), plain(OmegaConf.select(run_cfg, key))
        if new is None and old is None:      # a group choice (exp=, env=...): compare what it composes
            diff = config_diff(plain(run_cfg), plain(cfg))
            if not diff:
                continue
            what = f"; it composes another config ({'; '.join(diff[:3])}; run vs given)"
        elif new == old:
            continue
        else:
            what = f" ({key} is {old!r} in the run)"
        raise ConfigError(key, f"resume={run_dir} continues the run as its config.yaml says; the override `{o}` would "
                         f"change it{what}: drop it, or start a fresh run with it (with resume=, only threads=, "
                         f"progress=, device= and resume_epoch= apply)")


def summary(cfg, history, env_steps, wall_s, cpu_s, gamma) -> dict:
    """``summary.json``: the final epoch, the J curve, wall and CPU seconds (this process's, summed
    over resumed segments; CPU below wall means the run shared its cores), env steps and their rate.
    A shard's (``shard.count > 1``) counts its own runs and says which shard and seed it ran."""
    last = history[-1]
    (index, count), cfg = shard_of(cfg), job_config(cfg)
    shard = {"shard": {"index": index, "count": count, "seed": int(cfg.seed)}} if count > 1 else {}
    return {
        "name": cfg.name, "runs": int(cfg.runs), "epochs": int(last.epoch), "gamma": gamma,
        "final": {"J_mean": float(last.J.mean()), "J_std": float(last.J.std(unbiased=len(last.J) > 1)),
                  "L_mean": float(last.L.mean()), "L_std": float(last.L.std(unbiased=len(last.L) > 1))},
        "curve_J_mean": [round(float(h.J.mean()), 4) for h in history],
        "wall_s": round(wall_s, 2), "cpu_s": round(cpu_s, 2), "env_steps": int(env_steps),
        "env_steps_per_s": round(env_steps / max(wall_s, 1e-9), 1), **shard,
    }


def run(cfg: DictConfig, run_dir: Path, overrides: list[str] | None = None) -> dict:
    """Run (or, with ``resume``, continue) one experiment into ``run_dir``; returns the summary.
    ``overrides``: the command line's (Hydra's ``overrides.task``), checked against the run's config
    with ``resume`` (:func:`check_resume_overrides`); ``None`` skips that check."""
    if "irl" in cfg:  # IRL experiments (conf/exp/irl_*.yaml) run offline in irl/, see docs/irl.md
        from irl.experiments import run as run_irl

        return run_irl(cfg, run_dir)
    check_config(cfg)
    if cfg.resume:
        resume = Path(cfg.resume)
        run_cfg = _run_config(resume)
        if overrides:
            check_resume_overrides(overrides, cfg, run_cfg, resume)
        for key in RUNTIME_KEYS:            # how this segment runs: the command line's, or the run's
            if key in ("resume", "resume_epoch") or _given(overrides, key):
                run_cfg[key] = cfg[key]
        cfg, run_dir = run_cfg, resume
        torch.set_num_threads(cfg.threads)
        state = restore(resume, cfg.resume_epoch, cfg)
        env, agent, history = state["env"], state["agent"], state["history"]
        env_steps, wall_prev, cpu_prev = state["env_steps"], state["wall_s"], state["cpu_s"]
        eval_batches = state["eval_batches"]   # the final epoch's, for transitions/
    else:
        check_fresh_run_dir(run_dir)
        torch.set_num_threads(cfg.threads)
        env, agent = build(cfg)
        history, env_steps, wall_prev, cpu_prev, eval_batches = [], 0, 0.0, 0.0, []
    gamma = _gamma(cfg, env)
    out = RunDir(run_dir)
    if cfg.resume:
        out.remove_stray_transitions()   # a save interrupted before its rename
        out.write_metrics(history)       # resume_epoch= may continue from before the last epoch
    else:
        out.write_text("config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    out.write_text("graph.mmd", agent.to_mermaid())
    out.write_text("graph.dot", agent.to_dot())
    out.write_text("graph.txt", agent.describe() + "\n")
    trainer = Trainer(env, agent, train_episodes=cfg.trainer.train_episodes, eval_episodes=cfg.trainer.eval_episodes,
                      steps_per_batch=cfg.trainer.steps_per_batch, gamma=gamma,
                      max_batches_per_phase=cfg.trainer.max_batches_per_phase,
                      synchronous=cfg.trainer.synchronous,
                      idle_after_quota=bool(cfg.trainer.get("idle_after_quota") or False),
                      freeze=OmegaConf.to_container(cfg.trainer.freeze) if cfg.trainer.get("freeze") else None)
    trainer.env_steps = env_steps
    trainer.last_eval_batches = eval_batches
    logger = make_logger(cfg, run_dir)
    t0, c0 = time.perf_counter(), time.process_time()
    epochs = cfg.trainer.epochs
    start = history[-1].epoch + 1 if history else 0
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=epochs + 1, initial=start, desc=cfg.name, unit="epoch")
    for epoch in range(start, epochs + 1):
        keep = cfg.trainer.save_transitions and epoch == epochs
        res = trainer.evaluate(0, keep_batches=keep) if epoch == 0 else trainer.train_epoch(epoch, keep_batches=keep)
        history.append(res)
        logger.log_scalar("J_mean", float(res.J.mean()), step=epoch)
        logger.log_scalar("L_mean", float(res.L.mean()), step=epoch)
        for key, v in learner_scalars(res.learner_stats).items():
            logger.log_scalar(key, v, step=epoch)
        out.write_metrics(history)
        wall, cpu = wall_prev + time.perf_counter() - t0, cpu_prev + time.process_time() - c0
        # the final checkpoint keeps the batches transitions/ is made of: a run killed before
        # transitions/ is in place writes it on resume, without re-running anything
        out.save_checkpoint(checkpoint_content(cfg, epoch, history, env, agent, trainer.env_steps, wall, cpu,
                                               trainer.last_eval_batches if keep else None))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(J=f"{float(res.J.mean()):.2f}", L=f"{float(res.L.mean()):.1f}")
    if bar is not None:
        bar.close()
    if cfg.trainer.save_transitions and trainer.last_eval_batches:
        out.save_transitions(trainer.last_eval_batches)
    wall, cpu = wall_prev + time.perf_counter() - t0, cpu_prev + time.process_time() - c0
    s = summary(cfg, history, trainer.env_steps, wall, cpu, gamma)
    out.write_summary(s)
    out.plot_curves(history, title=cfg.name)
    if cfg.logger.backend == "wandb":
        logger.experiment.finish()
    return s


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def _hydra_main(cfg: DictConfig) -> float | None:
    """Hydra's task: run ``cfg`` into Hydra's run directory and print one summary line.  A config
    error the precheck could not see (e.g. with --config-path), a refused override with ``resume=``
    or an unusable checkpoint is one line on stderr and exit status 2."""
    try:
        s = run(cfg, Path(HydraConfig.get().runtime.output_dir), overrides=list(HydraConfig.get().overrides.task))
    except (ConfigError, CheckpointError) as e:
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        kind = "config error" if isinstance(e, ConfigError) else "checkpoint error"
        print(f"hcgl_torchrl: {kind}: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    if "irl" in cfg:
        from irl.experiments import report

        print(report(s))
        return None
    print(f"{s['name']}: final J {s['final']['J_mean']:.2f} +- {s['final']['J_std']:.2f}, L {s['final']['L_mean']:.1f}"
          f"  ({s['wall_s']:.0f} s, {s['env_steps_per_s']:,.0f} env steps/s)")
    return s["final"]["J_mean"]


def main() -> None:
    """Entry point of ``python train.py``: the config of every job the command line names is composed
    and validated first (:func:`hcgl_torchrl.config.cli.precheck`), so that a config error is one
    line on stderr and exit status 2, before Hydra creates any run directory; then Hydra runs."""
    precheck(sys.argv[1:], CONF_DIR)
    _hydra_main()


def _start() -> None:
    if not (CONF_DIR / "config.yaml").is_file():
        sys.exit(f"hcgl_torchrl.train: no conf/config.yaml at {CONF_DIR}; install the package from a checkout of "
                 f"the repository with `pip install -e .`")
    main()


def cli() -> None:
    """The ``hcgl-train`` console script: like ``python -m hcgl_torchrl.train``, with the current
    folder put first on ``sys.path`` (a console script does not do it) so your module imports."""
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    _start()


if __name__ == "__main__":
    _start()
