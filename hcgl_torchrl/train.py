"""Every experiment, from the repository or from a project folder of your own (docs/train.md).

    python train.py +exp=<name> [overrides]                                # in the repository
    python -m hcgl_torchrl.train --config-dir ./conf +exp=<name> [overrides]  # in your folder
    hcgl-train --config-dir ./conf +exp=<name> [overrides]                 # the same, console script

Hydra composes the repository's ``conf/config.yaml`` (every key has a comment) with
``conf/exp/<name>.yaml``; ``--config-dir`` adds a folder of your own whose groups (``exp/``,
``env/``, ``agent/``...) are searched too, and the current folder is on ``sys.path`` so that
``_target_: mymodule.make_env`` imports your module.

The env contract (:func:`make_env`): ``cfg.env`` is called as ``factory(batch_size=[runs,
envs_per_run], seed=seed[, dtype=...], **its keys)`` and returns a TorchRL ``EnvBase`` of batch size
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

import inspect
import os
import sys
import time
import warnings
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
from hcgl_torchrl.runtime.outputs import RunDir
from hcgl_torchrl.runtime.trainer import Trainer

#: The repository's ``conf/`` (next to the package in a checkout, as ``pip install -e .`` leaves it).
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"

#: Resolver of ``hydra.run.dir`` in ``conf/config.yaml``: this process's id, so that two runs started
#: in the same second (same timestamp, same seed) never share a directory.
OmegaConf.register_new_resolver("hcgl_pid", lambda: os.getpid(), replace=True, use_cache=True)

#: The W&B run id of a run directory, read by ``resume=`` to continue the same W&B run.
WANDB_ID = "wandb_id.txt"

__all__ = ["CONF_DIR", "WANDB_ID", "check_config", "check_fresh_run_dir", "learner_scalars", "observation_key",
           "env_gamma", "make_env", "build", "run", "main", "cli"]


def check_config(cfg: DictConfig) -> None:
    """:func:`hcgl_torchrl.config.validate`: one-line :class:`~hcgl_torchrl.config.ConfigError` naming the
    first unknown, wrongly typed or out-of-range key and what is allowed (docs/train.md, "Config keys
    and their checks")."""
    validate(cfg)


def build(cfg: DictConfig):
    """The env and the compiled agent of ``cfg``; every contract check runs before the agent is built."""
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
    return env, graph.compile(env=env, **kw)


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
        raise ValueError(f"run directory {run_dir} already holds a run ({', '.join(used)}); continue it with "
                         f"resume={run_dir}, or start a fresh run elsewhere with hydra.run.dir=<new dir>")


def summary(cfg, history, env_steps, wall_s, cpu_s, gamma) -> dict:
    """``summary.json``: the final epoch, the J curve, wall and CPU seconds (this process's, summed
    over resumed segments; CPU below wall means the run shared its cores), env steps and their rate."""
    last = history[-1]
    return {
        "name": cfg.name, "runs": int(cfg.runs), "epochs": int(last.epoch), "gamma": gamma,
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
        if "name" not in cfg and "exp" in cfg:         # a run directory from before the key was `name`
            cfg.name = cfg.exp
        torch.set_num_threads(cfg.threads)
        env, agent, history = state["env"], state["agent"], state["history"]
        env_steps, wall_prev = state["env_steps"], state["wall_s"]
        cpu_prev = state.get("cpu_s", 0.0)   # older checkpoints did not record it
        eval_batches = state.get("eval_batches") or []   # the final epoch's, for transitions/
        if (cfg.trainer.save_transitions and state["epoch"] == cfg.trainer.epochs and not eval_batches
                and not (run_dir / "transitions").exists()):
            warnings.warn(f"resume={resume}: transitions/ is missing and the final checkpoint (from an older "
                          f"version) does not hold its batches; start a fresh run to write it", stacklevel=2)
    else:
        check_fresh_run_dir(run_dir)
        torch.set_num_threads(cfg.threads)
        env, agent = build(cfg)
        history, env_steps, wall_prev, cpu_prev, eval_batches = [], 0, 0.0, 0.0, []
    gamma = _gamma(cfg, env)
    out = RunDir(run_dir)
    if cfg.resume:
        out.remove_stray_transitions()   # a save interrupted before its rename
    else:
        out.write_text("config.yaml", OmegaConf.to_yaml(cfg, resolve=True))
    out.write_text("graph.mmd", agent.to_mermaid())
    out.write_text("graph.dot", agent.to_dot())
    out.write_text("graph.txt", agent.describe() + "\n")
    trainer = Trainer(env, agent, train_episodes=cfg.trainer.train_episodes, eval_episodes=cfg.trainer.eval_episodes,
                      steps_per_batch=cfg.trainer.steps_per_batch, gamma=gamma,
                      max_batches_per_phase=cfg.trainer.max_batches_per_phase,
                      synchronous=bool(cfg.trainer.get("synchronous") or False),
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
        out.save_checkpoint({"epoch": epoch, "history": history, "env": env, "agent": agent,
                             "env_steps": trainer.env_steps, "wall_s": wall, "cpu_s": cpu,
                             **({"eval_batches": trainer.last_eval_batches} if keep else {})})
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
    """Hydra's task: run ``cfg`` into Hydra's run directory and print one summary line."""
    try:
        s = run(cfg, Path(HydraConfig.get().runtime.output_dir))
    except ConfigError as e:      # a job precheck could not see (e.g. --config-path): still one line
        if os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        print(f"hcgl_torchrl: config error: {e}", file=sys.stderr)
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
