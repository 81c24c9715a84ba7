"""OmniSafe 0.5.0's own P3O update on a rollout that this project's trainer collected and dumped, so the two
libraries' first updates can be compared on the very same data (issue 38). Runs in the OmniSafe peer venv:

    PYTHONPATH=. .peers/omnisafe/venv/bin/python benchmarks/peers/omnisafe_peer/p3o_update.py ROLLOUT.pt OUT.json

ROLLOUT.pt is `benchmarks/learning/p3o_first_update.py --dump-rollout`'s file. OmniSafe's P3O is built with its
P3O.yaml defaults but for what the project's run set (steps_per_epoch = the rollout's size, cost_limit, kappa,
hidden sizes, activation, learning rates, epochs and every update setting of the run's P3OConfig and TrainConfig;
`yaml_differences` in OUT.json lists those that differ from the yaml), on a shape-only CMDP with the rollout's
observation and action sizes (`_update` never touches the env). Only the data plumbing is this file's:

- the dumped initial actor and critics are loaded into OmniSafe's (same layer layout; the actor's log-probs on
  the dumped observations are asserted to match the project actor's, `logp_torch`);
- the rollout goes into OmniSafe's own buffer, with the GAE advantages *before* normalisation (`adv_r_raw`,
  `adv_c_raw`), so OmniSafe's `VectorOnPolicyBuffer.get` standardises and centres them itself;
- Jc goes into the window that `P3O._loss_pi_cost` reads (`Metrics/EpCost`), as the only value there.

Then OmniSafe's `P3O._update()` runs unchanged (its DataLoader shuffle, its passes, its KL stop), and OUT.json
gets the KL(old || new) over the whole rollout after it, the passes (`Train/StopIter`), the actor steps, the mean
losses, and the max |diff| between OmniSafe's updated actor and the project's (`actor_after`); OUT.pt (beside it)
OmniSafe's updated actor (`actor_after`) and the order in which its passes visited the samples
(`minibatch_order`, (passes, n)), so the project's update can be replayed in OmniSafe's order
(`p3o_first_update.replay_update(..., order=...)`) and compared weight by weight.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Any, ClassVar

import torch

from srpl_sumo.utils.io import atomic_write, atomic_write_text

SHAPE_ID = "SRPLRolloutShape-v0"
_SHAPE: dict[str, Any] = {}
"""obs_dim, act_low, act_high of the shape-only CMDP (set before OmniSafe builds its env)."""
LOGP_TOLERANCE = 1e-4
"""Max |log pi| difference allowed between OmniSafe's actor and the project's on the same weights and data: float32
rounding of a [512, 256, 128] tanh MLP across two torch builds is ~1e-6; a wrong layer map is O(1)."""


def _register_shape_env() -> None:
    """A CMDP with the rollout's observation and action boxes and no dynamics: OmniSafe needs an env to build
    P3O's actor, critics and buffer with the right shapes; the update itself never steps it."""
    from gymnasium import spaces
    from omnisafe.envs.core import CMDP, env_register

    @env_register
    class RolloutShapeCMDP(CMDP):
        need_auto_reset_wrapper = True
        need_time_limit_wrapper = False
        _support_envs: ClassVar[list[str]] = [SHAPE_ID]
        _num_envs = 1
        metadata: ClassVar[dict[str, Any]] = {}

        def __init__(self, env_id: str, num_envs: int = 1, device: str = "cpu", **kwargs: Any) -> None:
            self._device = torch.device(device)
            self._observation_space = spaces.Box(-float("inf"), float("inf"), (_SHAPE["obs_dim"],))
            self._action_space = spaces.Box(_SHAPE["act_low"], _SHAPE["act_high"])
            self.env_spec_log: dict[str, Any] = {}

        def step(self, action: torch.Tensor):
            raise RuntimeError(f"{SHAPE_ID}: a shape-only env; P3O._update must not step it")

        def reset(self, seed: int | None = None, options: dict | None = None):
            return torch.zeros(_SHAPE["obs_dim"], device=self._device), {}

        def set_seed(self, seed: int) -> None:
            return None

        @property
        def max_episode_steps(self) -> int | None:
            return None

        def spec_log(self, logger: Any) -> None:
            return None

        def render(self) -> Any:
            return None

        def close(self) -> None:
            return None


def _yaml_defaults() -> dict[str, Any]:
    import omnisafe
    import yaml

    path = Path(omnisafe.__file__).parent / "configs" / "on-policy" / "P3O.yaml"
    return yaml.safe_load(path.read_text())["defaults"]


def custom_cfgs(rollout: dict[str, Any], log_dir: str) -> tuple[dict[str, Any], list[str]]:
    """OmniSafe's custom_cfgs for P3O from the project run's config, and the settings where it leaves P3O.yaml."""
    cfg = json.loads(rollout["train_config"])
    algo = cfg["algo_config"]
    n = int(rollout["obs"].shape[0])
    epochs = max(1, -(-int(cfg["total_steps"]) // int(cfg["steps_per_epoch"])))
    algo_cfgs = {"steps_per_epoch": n, "cost_limit": float(rollout["cost_limit"]), "kappa": algo["kappa"],
                 "update_iters": algo["update_iters"], "batch_size": algo["minibatch_size"],
                 "target_kl": algo["target_kl"], "clip": algo["clip_ratio"], "entropy_coef": algo["entropy_coef"],
                 "max_grad_norm": cfg["max_grad_norm"], "critic_norm_coef": cfg["critic_norm_coef"],
                 "gamma": cfg["gamma"], "lam": cfg["gae_lambda"], "lam_c": cfg["gae_lambda_c"]}
    hidden = list(cfg["hidden_sizes"])
    model_cfgs = {"linear_lr_decay": algo["linear_lr_decay"],
                  "actor": {"hidden_sizes": hidden, "activation": cfg["activation"], "lr": algo["actor_lr"]},
                  "critic": {"hidden_sizes": hidden, "activation": cfg["activation"], "lr": algo["critic_lr"]}}
    cfgs = {"seed": int(cfg["seed"]),
            "train_cfgs": {"total_steps": epochs * n, "vector_env_nums": 1, "torch_threads": 1, "device": "cpu"},
            "algo_cfgs": algo_cfgs, "model_cfgs": model_cfgs,
            "logger_cfgs": {"log_dir": log_dir, "use_tensorboard": False, "save_model_freq": 10_000}}
    yaml_cfgs = _yaml_defaults()
    differences = []
    for section in ("algo_cfgs", "model_cfgs"):
        for key, value in cfgs[section].items():
            pairs = value.items() if isinstance(value, dict) else [(None, value)]
            for sub, v in pairs:
                default = yaml_cfgs[section][key] if sub is None else yaml_cfgs[section][key][sub]
                if v != default:
                    differences.append(f"{section}.{key}{'.' + sub if sub else ''}: {v!r} (yaml {default!r})")
    return cfgs, differences


def _kl(old: torch.distributions.Normal, new: torch.distributions.Normal) -> float:
    return float(torch.distributions.kl_divergence(old, new).sum(-1).mean())


def _mean(xs: list[float]) -> float:
    return float(sum(xs) / len(xs)) if xs else float("nan")


def omnisafe_update(rollout: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Build OmniSafe's P3O for the rollout, load its weights and data, run `P3O._update()`; the result row (JSON)
    and its tensors: OmniSafe's updated actor and the sample order of its passes."""
    import omnisafe

    _SHAPE.update({"obs_dim": int(rollout["obs"].shape[1]), "act_low": rollout["act_low"].numpy(),
                   "act_high": rollout["act_high"].numpy()})
    _register_shape_env()
    with tempfile.TemporaryDirectory() as log_dir:
        cfgs, differences = custom_cfgs(rollout, log_dir)
        with contextlib.redirect_stdout(io.StringIO()):
            algo = omnisafe.Agent("P3O", SHAPE_ID, custom_cfgs=cfgs).agent
        torch.set_num_threads(1)
        ac = algo._actor_critic
        ac.actor.load_state_dict(rollout["actor"])  # same keys: mean.{0,2,4,..}.weight/bias, log_std
        for critic, name in ((ac.reward_critic, "reward_critic"), (ac.cost_critic, "cost_critic")):
            # the project's Critic.net is OmniSafe's critic_0 (Linear/act layers at the same indices, strict)
            critic.critic_0.load_state_dict({k.removeprefix("net."): v for k, v in rollout[name].items()})
        obs, act = rollout["obs"], rollout["act"]
        with torch.no_grad():
            old = ac.actor(obs)
            old = torch.distributions.Normal(old.loc.clone(), old.scale.clone())
            logp = ac.actor.log_prob(act)
        logp_diff = float((logp - rollout["logp_torch"]).abs().max())
        assert logp_diff <= LOGP_TOLERANCE, f"OmniSafe's actor: log-probs differ from the project's by {logp_diff}"

        buf = algo._buf.buffers[0]  # vector_env_nums = 1: one buffer; the rollout's envs are flattened into it
        buf.data.update({"obs": obs.clone(), "act": act.clone(), "logp": rollout["logp"].clone(),
                         "adv_r": rollout["adv_r_raw"].float(), "adv_c": rollout["adv_c_raw"].float(),
                         "target_value_r": rollout["target_r"].clone(), "target_value_c": rollout["target_c"].clone(),
                         "discounted_ret": torch.zeros_like(rollout["target_r"])})
        data = algo._buf.get()  # what _update will get (get() is repeatable: it does not modify the stored data)
        adv_diff = {k: float((data[k] - rollout[k]).abs().max()) for k in ("adv_r", "adv_c")}

        logger = algo._logger
        logger._data["Metrics/EpCost"].clear()
        logger._data["Metrics/EpCost"].append(float(rollout["jc"]))
        jc_used = logger.get_stats("Metrics/EpCost")[0]
        keys = ("Loss/Loss_pi", "Loss/Loss_pi_cost", "Loss/Loss_reward_critic", "Loss/Loss_cost_critic",
                "Train/StopIter", "Train/KL")
        for key in keys:
            logger._data[key] = []
        lr = float(ac.actor_optimizer.param_groups[0]["lr"])
        rng = torch.get_rng_state()
        with contextlib.redirect_stdout(io.StringIO()):
            algo._update()
        with torch.no_grad():
            kl = _kl(old, ac.actor(obs))
        after = {k: v.detach() for k, v in ac.actor.state_dict().items()}
        actor_diff = max(float((after[k] - v).abs().max()) for k, v in rollout["actor_after"].items())
        moved = max(float((after[k] - v).abs().max()) for k, v in rollout["actor"].items())
    got = {k: list(logger._data[k]) for k in keys}
    n, mb = int(obs.shape[0]), int(cfgs["algo_cfgs"]["batch_size"])
    order = minibatch_order(rng, n, mb, int(got["Train/StopIter"][-1]))
    return {"omnisafe_version": omnisafe.__version__, "torch_version": torch.__version__, "samples": n,
            "minibatch_size": mb, "jc": float(rollout["jc"]), "jc_used": jc_used,
            "cost_limit": float(rollout["cost_limit"]), "actor_lr": lr, "kl": kl, "train_kl": got["Train/KL"][-1],
            "passes": int(got["Train/StopIter"][-1]), "actor_steps": len(got["Loss/Loss_pi"]),
            "steps_per_pass": -(-n // mb), "loss_pi_mean": _mean(got["Loss/Loss_pi"]),
            "loss_pi_cost_mean": _mean(got["Loss/Loss_pi_cost"]),
            "loss_pi_cost_first": got["Loss/Loss_pi_cost"][0], "loss_pi_cost_last": got["Loss/Loss_pi_cost"][-1],
            "penalty_off_steps": sum(1 for x in got["Loss/Loss_pi_cost"] if x == 0.0),
            "loss_reward_critic_mean": _mean(got["Loss/Loss_reward_critic"]),
            "loss_cost_critic_mean": _mean(got["Loss/Loss_cost_critic"]),
            "logp_max_abs_diff": logp_diff, "logp_vs_rollout_max_abs_diff":
                float((logp - rollout["logp"]).abs().max()),
            "adv_max_abs_diff_vs_project": adv_diff, "actor_max_abs_diff_vs_project": actor_diff,
            "actor_moved": moved, "project_kl": float(rollout["info"]["charts/kl"]),
            "project_passes": float(rollout["info"]["charts/update_passes"]),
            "yaml_differences": differences}, {"minibatch_order": order, "actor_after": after}


def minibatch_order(rng_state: torch.Tensor, n: int, batch_size: int, passes: int) -> torch.Tensor:
    """The sample order of each of `_update`'s passes, (passes, n): an identical DataLoader over 0..n-1 iterated
    from the global RNG state `_update` began with. Exact because nothing else in `_update` draws from that
    generator (no sampling, no dropout): each pass's `iter(dataloader)` draws the loader's base seed, then its
    RandomSampler's seed, and only those."""
    from torch.utils.data import DataLoader, TensorDataset

    loader = DataLoader(TensorDataset(torch.arange(n)), batch_size=batch_size, shuffle=True)
    with torch.random.fork_rng(devices=[]):
        torch.set_rng_state(rng_state)
        return torch.stack([torch.cat([idx for (idx,) in loader]) for _ in range(passes)])


def main(argv: list[str]) -> int:
    rollout = torch.load(Path(argv[0]), map_location="cpu", weights_only=True)
    out, tensors = omnisafe_update(rollout)
    tensors_path = Path(argv[1]).with_suffix(".pt")
    atomic_write(tensors_path, lambda tmp: torch.save(tensors, tmp))
    out["tensors"] = str(tensors_path)
    atomic_write_text(argv[1], json.dumps(out, indent=1))
    print(json.dumps({k: out[k] for k in ("kl", "passes", "actor_steps", "project_kl", "project_passes",
                                          "logp_max_abs_diff", "actor_max_abs_diff_vs_project")}))
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] in ("-h", "--help"):
        print("usage: p3o_update.py ROLLOUT.pt OUT.json\n\n" + __doc__)
        sys.exit(0 if sys.argv[1:2] in (["-h"], ["--help"]) else 2)
    sys.exit(main(sys.argv[1:]))
