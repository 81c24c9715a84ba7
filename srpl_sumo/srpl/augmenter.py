"""SRPL for any learner: label finished episodes, train S2C between epochs, append S2C_target(s) to the obs."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from typing import Any

import numpy as np
import torch

from .buffer import HistoryBuffer, LabelBuffer
from .config import S2CConfig
from .diagnostics import expected_calibration_error, majority_margin_p, top1_accuracy, violation_auroc
from .labels import steps_to_cost_labels
from .model import S2CModel, TargetProbs, numpy_features, scale_log_probs

STATE_VERSION = 2
_NUMPY_MAX_ROWS = 4  # up to here numpy beats eager torch; beyond, numpy's BLAS threads can stall on a busy machine
_EVAL_CHUNK = 4096
_LEGACY = {"buffer": "fifo", "p_input": "raw", "s2c_input": "raw"}
"""What a version-1 state (before these options existed) did."""


class SRPLAugmenter:
    """Owns the online S2C model, its target copy, the label buffers and the S2C optimiser.

    The learner calls, per epoch: `augment` on every observation it feeds to the policy and critics
    during the rollout (the update reuses those stored inputs, so old log-probabilities stay valid),
    `add_episode` for every finished episode (raw observations), then `update()` once before the policy
    update; a new target model takes effect from the next rollout. The appended features come from the
    target model and carry no gradient.

    With `s2c_input="normalized"` the S2C model reads what the policy reads: the learner's normaliser applied to
    the raw observation (`attach_normalizer`; without one, the raw observation). Buffers keep raw states, and
    every training round and diagnostic normalises them with the normaliser as it is then, the one the next
    rollout starts from.
    """

    def __init__(self, obs_dim: int, config: S2CConfig | None = None, seed: int = 0, device: str = "cpu") -> None:
        if isinstance(obs_dim, bool) or not isinstance(obs_dim, (int, np.integer)) or obs_dim < 1:
            raise ValueError(f"SRPLAugmenter: obs_dim must be a positive int, got {obs_dim!r}")
        self.obs_dim = int(obs_dim)
        self.config = config if config is not None else S2CConfig()
        self.seed = int(seed)
        self.device = torch.device(device)
        self.normalizer: Any = None
        with torch.random.fork_rng(devices=[]):  # never draws from the trainer's RNG: SRPL and baseline stay paired
            torch.manual_seed(self.seed)
            self.model = S2CModel(self.obs_dim, self.config.n_bins, self.config.hidden).to(self.device)
        self.target = copy.deepcopy(self.model)
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=self.config.lr)
        self._new_buffers()
        self._rng = np.random.default_rng(self.seed)
        self.rounds = 0
        self.trained_rounds = 0
        self.target_round = 0
        self.episodes_added = 0
        self._sync_target(count=False)

    def _new_buffers(self) -> None:
        cfg = self.config
        if cfg.buffer == "history":
            self.buffer: HistoryBuffer | LabelBuffer = HistoryBuffer(cfg.bin_capacity, self.obs_dim, cfg.n_bins,
                                                                     self.seed, cfg.bin_weights, cfg.recent_window)
        else:
            self.buffer = LabelBuffer(cfg.buffer_size, self.obs_dim)
        self.heldout = LabelBuffer(cfg.heldout_size, self.obs_dim)

    @property
    def extra_dim(self) -> int:
        """Width appended to the observation: one feature per steps-to-cost bin."""
        return self.config.n_bins

    @property
    def reads_normalized(self) -> bool:
        """True: callers pass the normalised observation (the policy's input) to `augment`/`features`."""
        return self.config.s2c_input == "normalized"

    def attach_normalizer(self, normalizer: Any) -> None:
        """The learner's observation normaliser (an object called on raw arrays), used to train and evaluate."""
        self.normalizer = normalizer

    def s2c_inputs(self, raw_obs: np.ndarray) -> np.ndarray:
        """What the S2C model reads for raw observations: normalised by the attached normaliser, or raw."""
        if self.reads_normalized and self.normalizer is not None:
            return np.asarray(self.normalizer(raw_obs), dtype=np.float32)
        return np.asarray(raw_obs, dtype=np.float32)

    def _sync_target(self, count: bool = True) -> None:
        self.target.load_state_dict(self.model.state_dict())
        self.target.eval()
        self._target_np = self.target.numpy_weights() if self.device.type == "cpu" else None
        if count:
            self.target_round = self.trained_rounds

    def _check(self, x: torch.Tensor, where: str) -> tuple[tuple[int, ...], int]:
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"SRPLAugmenter.{where}: expected last dim {self.obs_dim}, got shape {tuple(x.shape)}")
        return tuple(x.shape[:-1]), math.prod(x.shape[:-1])

    def probs(self, s2c_obs: torch.Tensor) -> torch.Tensor:
        """S2C_target(s2c_obs): (..., n_bins) probabilities, detached, on the input's device."""
        self._check(s2c_obs, "probs")
        with torch.no_grad():
            p = self.target.probs(s2c_obs.detach().to(self.device, torch.float32))
        return p.to(s2c_obs.device)

    def features(self, s2c_obs: torch.Tensor) -> torch.Tensor:
        """What actor and critics get from the target for `s2c_obs` (`p_input`: p or scaled log p), detached."""
        lead, rows = self._check(s2c_obs, "features")
        p_input = self.config.p_input
        if self._target_np is not None and rows <= _NUMPY_MAX_ROWS and s2c_obs.device.type == "cpu":
            x = s2c_obs.detach().reshape(rows, self.obs_dim).numpy()
            return torch.from_numpy(numpy_features(self._target_np, x, p_input)).reshape(*lead, self.extra_dim)
        with torch.no_grad():
            logits = self.target(s2c_obs.detach().to(self.device, torch.float32))
            f = scale_log_probs(torch.log_softmax(logits, -1)) if p_input == "log" else torch.softmax(logits, -1)
        return f.to(s2c_obs.device)

    def rollout_probs(self) -> TargetProbs:
        """The target's features as a picklable numpy function for the rollout workers (frozen until the next
        sync); its `reads_normalized` says which observation to feed it."""
        weights = self._target_np if self._target_np is not None else self.target.numpy_weights()
        return TargetProbs(weights, self.config.p_input, self.reads_normalized)

    def augment(self, policy_obs: torch.Tensor, s2c_obs: torch.Tensor | None = None) -> torch.Tensor:
        """[policy_obs, features(s2c_obs)]; `s2c_obs` defaults to `policy_obs` (see `reads_normalized`)."""
        f = self.features(policy_obs if s2c_obs is None else s2c_obs)
        return torch.cat([policy_obs, f.to(policy_obs.device, policy_obs.dtype)], dim=-1)

    def add_episode(self, raw_obs: np.ndarray, costs: np.ndarray, truncated: bool) -> None:
        """Label one episode (Algorithm 1) and store its states; `truncated` = cut before it terminated."""
        obs = np.asarray(raw_obs, dtype=np.float32)
        c = np.asarray(costs, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"SRPLAugmenter.add_episode: raw_obs must be (T, {self.obs_dim}), got {obs.shape}")
        if c.shape != (obs.shape[0],):
            raise ValueError(f"SRPLAugmenter.add_episode: costs must be ({obs.shape[0]},), got {c.shape}")
        if obs.shape[0] == 0:
            return
        if not np.all(np.isfinite(obs)):
            raise ValueError("SRPLAugmenter.add_episode: raw_obs contains NaN or inf")
        cfg = self.config
        bins = steps_to_cost_labels(c, cfg.horizon, cfg.bin_size, truncated=bool(truncated),
                                    truncation=cfg.truncation)
        keep = bins >= 0
        if not keep.all():
            obs, bins = obs[keep], bins[keep]
        self.episodes_added += 1
        if obs.shape[0] == 0:
            return
        if self.episodes_added % cfg.heldout_every == 0:
            self.heldout.add(obs, bins, self.episodes_added)
        else:
            self.buffer.add(obs, bins)

    def update(self) -> dict[str, float]:
        """One S2C training round (`updates_per_epoch` minibatch steps); the target is copied on the first trained
        round and then every `target_update_period` trained rounds.

        Returns the held-out diagnostics of `evaluate()` (online and target model), the mean minibatch
        `train_loss` (NaN when not trained), `buffer_size` (states stored), `buffer_seen` (labelled states ever
        added), `heldout_size`, `trained` and `target_updated` (0/1) and `target_age` (trained rounds since the
        target's copy).
        """
        cfg = self.config
        self.rounds += 1
        trained = len(self.buffer) >= cfg.min_buffer_size
        target_updated = False
        train_loss = float("nan")
        if trained:
            self.model.train()
            total = 0.0
            for _ in range(cfg.updates_per_epoch):
                obs, bins = self.buffer.sample(cfg.batch_size, self._rng)
                loss = self.model.nll_loss(torch.from_numpy(self.s2c_inputs(obs)).to(self.device),
                                           torch.from_numpy(bins).to(self.device))
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                total += float(loss.detach())
            train_loss = total / cfg.updates_per_epoch
            self.trained_rounds += 1
            if (self.trained_rounds - 1) % cfg.target_update_period == 0:
                self._sync_target()
                target_updated = True
        out = self.evaluate()
        seen = getattr(self.buffer, "seen", None)
        out.update(train_loss=train_loss, buffer_size=float(len(self.buffer)),
                   buffer_seen=float(seen.sum()) if seen is not None else float(len(self.buffer)),
                   heldout_size=float(len(self.heldout)), trained=float(trained),
                   target_updated=float(target_updated), target_age=float(self.trained_rounds - self.target_round))
        return out

    def _heldout_log_probs(self, model: torch.nn.Module, obs: np.ndarray) -> np.ndarray:
        model.eval()
        chunks = []
        with torch.no_grad():
            for i in range(0, obs.shape[0], _EVAL_CHUNK):
                x = torch.from_numpy(obs[i:i + _EVAL_CHUNK]).to(self.device)
                chunks.append(torch.log_softmax(model(x), dim=-1).cpu().numpy())
        return np.concatenate(chunks).astype(np.float64)

    def evaluate(self) -> dict[str, float]:
        """Held-out diagnostics of the online model (`loss`, `accuracy`, `ece`, `auroc`, `skill`) and of the target
        the policy sees (the same with a `target_` prefix), and what the label frequencies alone achieve.

        - `loss`: NLL; `prior_loss`: the held-out labels' NLL under their own frequencies (the label entropy);
          `skill` = 1 - loss / prior_loss, the share of that entropy the model explains (> 0: it knows more
          about a state than the label frequencies do).
        - `accuracy`: top-1; `majority_accuracy`: always guessing the most frequent held-out bin.
        - `auroc`: `violation_auroc`, how well P(violation within the horizon) ranks states with a violation ahead
          above the others (0.5: no better than chance); `near_share`: the share of such states.
        - `ece`: top-label expected calibration error.
        - `margin_p`: `majority_margin_p`, one-sided p-value of accuracy > majority, by held-out episode
          (`heldout_episodes` of them; NaN for states restored from before episode ids were kept)."""
        keys = ("loss", "accuracy", "ece", "auroc", "skill", "margin_p", "target_loss", "target_accuracy",
                "target_ece", "target_auroc", "target_skill", "target_margin_p", "majority_accuracy", "prior_loss",
                "near_share", "heldout_episodes")
        if len(self.heldout) == 0:
            return {k: float("nan") for k in keys}
        raw, bins = self.heldout.arrays()
        groups = self.heldout.groups()
        obs = self.s2c_inputs(raw)
        counts = np.bincount(bins, minlength=self.extra_dim)
        freq = counts[counts > 0] / bins.size
        prior_loss = float(-np.sum(freq * np.log(freq)))
        out = {"majority_accuracy": float(counts.max() / bins.size), "prior_loss": prior_loss,
               "near_share": float(np.mean(bins < self.extra_dim - 1)),
               "heldout_episodes": float(np.unique(groups).size) if np.all(groups >= 0) else float("nan")}
        for prefix, model in (("", self.model), ("target_", self.target)):
            log_p = self._heldout_log_probs(model, obs)
            p = np.exp(log_p)
            loss = float(-np.mean(log_p[np.arange(bins.size), bins]))
            out.update({f"{prefix}loss": loss, f"{prefix}accuracy": top1_accuracy(p, bins),
                        f"{prefix}ece": expected_calibration_error(p, bins),
                        f"{prefix}auroc": violation_auroc(p, bins),
                        f"{prefix}margin_p": majority_margin_p(p, bins, groups),
                        f"{prefix}skill": 1.0 - loss / prior_loss if prior_loss > 0 else float("nan")})
        return {k: out[k] for k in keys}

    def state_dict(self, include_buffers: bool = True) -> dict:
        """Plain tensors/ints/strings (loads with torch.load(weights_only=True)); with buffers it resumes
        training exactly, without them it is enough to run a trained policy."""
        state = {"version": STATE_VERSION, "obs_dim": self.obs_dim, "seed": self.seed,
                 "config": json.dumps(dataclasses.asdict(self.config)),
                 "model": self.model.state_dict(), "target": self.target.state_dict(),
                 "optimizer": self.optimizer.state_dict(), "rounds": self.rounds,
                 "trained_rounds": self.trained_rounds, "target_round": self.target_round,
                 "episodes_added": self.episodes_added, "rng": json.dumps(self._rng.bit_generator.state)}
        if include_buffers:
            state["buffer"] = self.buffer.state_dict()
            state["heldout"] = self.heldout.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore from `state_dict()`; buffers are restored when present, else left empty. A version-1 state
        (raw p, raw S2C input, FIFO buffer) switches this augmenter's config to what that run did."""
        version = state.get("version")
        if version not in (1, STATE_VERSION):
            raise ValueError(f"SRPLAugmenter.load_state_dict: version {version!r} is not {STATE_VERSION}")
        if int(state["obs_dim"]) != self.obs_dim:
            raise ValueError(f"SRPLAugmenter.load_state_dict: obs_dim {state['obs_dim']} does not match "
                             f"{self.obs_dim}")
        saved = _config_from_json(state["config"], legacy=version == 1)
        if (saved.n_bins, saved.hidden) != (self.config.n_bins, self.config.hidden):
            raise ValueError(f"SRPLAugmenter.load_state_dict: saved model has {saved.n_bins} bins and hidden "
                             f"{saved.hidden}, this one {self.config.n_bins} and {self.config.hidden}")
        if version == 1:
            self.config = dataclasses.replace(self.config, **_LEGACY)
        self.model.load_state_dict(state["model"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rounds = int(state["rounds"])
        self.trained_rounds = int(state["trained_rounds"])
        self.target_round = int(state.get("target_round", 0))
        self.episodes_added = int(state["episodes_added"])
        self._rng.bit_generator.state = json.loads(state["rng"])
        self._new_buffers()
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
        if "heldout" in state:
            self.heldout.load_state_dict(state["heldout"])
        self.target.eval()
        self._target_np = self.target.numpy_weights() if self.device.type == "cpu" else None

    @classmethod
    def from_state_dict(cls, state: dict, device: str = "cpu") -> SRPLAugmenter:
        """Rebuild an augmenter (config, seed, obs_dim from the checkpoint) for evaluation or resuming."""
        config = _config_from_json(state["config"], legacy=state.get("version") == 1)
        aug = cls(int(state["obs_dim"]), config, int(state["seed"]), device)
        aug.load_state_dict(state)
        return aug


def _config_from_json(text: str, legacy: bool) -> S2CConfig:
    d = json.loads(text)
    if legacy:
        d = {**d, **_LEGACY}
    d["hidden"] = tuple(d["hidden"])
    return S2CConfig(**d)
