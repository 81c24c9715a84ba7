"""SRPL for any learner: label finished episodes, train S2C between epochs, append S2C_target(s) to the obs."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import torch

from .buffer import LabelBuffer
from .config import S2CConfig
from .diagnostics import expected_calibration_error, top1_accuracy
from .labels import steps_to_cost_labels
from .model import S2CModel, TargetProbs, numpy_probs

STATE_VERSION = 1
_NUMPY_MAX_ROWS = 4  # up to here numpy beats eager torch; beyond, numpy's BLAS threads can stall on a busy machine
_EVAL_CHUNK = 4096


class SRPLAugmenter:
    """Owns the online S2C model, its target copy, the label buffers and the S2C optimiser.

    The learner calls, per epoch: `augment` on every observation it feeds to the policy and critics
    during the rollout (the update reuses those stored inputs, so old log-probabilities stay valid),
    `add_episode` for every finished episode, then `update()` once before the policy update; a new
    target model takes effect from the next rollout. The appended probabilities come from the target
    model and carry no gradient.
    """

    def __init__(self, obs_dim: int, config: S2CConfig | None = None, seed: int = 0, device: str = "cpu") -> None:
        if isinstance(obs_dim, bool) or not isinstance(obs_dim, (int, np.integer)) or obs_dim < 1:
            raise ValueError(f"SRPLAugmenter: obs_dim must be a positive int, got {obs_dim!r}")
        self.obs_dim = int(obs_dim)
        self.config = config if config is not None else S2CConfig()
        self.seed = int(seed)
        self.device = torch.device(device)
        cfg = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.model = S2CModel(self.obs_dim, cfg.n_bins, cfg.hidden).to(self.device)
        self.target = S2CModel(self.obs_dim, cfg.n_bins, cfg.hidden).to(self.device)
        self.target.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=cfg.lr)
        self.buffer = LabelBuffer(cfg.buffer_size, self.obs_dim)
        self.heldout = LabelBuffer(cfg.heldout_size, self.obs_dim)
        self._rng = np.random.default_rng(self.seed)
        self.rounds = 0
        self.trained_rounds = 0
        self.episodes_added = 0
        self._sync_target()

    @property
    def extra_dim(self) -> int:
        """Width appended to the observation: one probability per steps-to-cost bin."""
        return self.config.n_bins

    def _sync_target(self) -> None:
        self.target.load_state_dict(self.model.state_dict())
        self.target.eval()
        self._target_np = self.target.numpy_weights() if self.device.type == "cpu" else None

    def probs(self, raw_obs: torch.Tensor) -> torch.Tensor:
        """S2C_target(raw_obs): (..., n_bins) probabilities, detached, on raw_obs's device."""
        if raw_obs.shape[-1] != self.obs_dim:
            raise ValueError(f"SRPLAugmenter.probs: expected last dim {self.obs_dim}, got shape {tuple(raw_obs.shape)}")
        lead = raw_obs.shape[:-1]
        rows = math.prod(lead)
        if self._target_np is not None and rows <= _NUMPY_MAX_ROWS and raw_obs.device.type == "cpu":
            x = raw_obs.detach().reshape(rows, self.obs_dim).numpy()
            return torch.from_numpy(numpy_probs(self._target_np, x)).reshape(*lead, self.extra_dim)
        with torch.no_grad():
            p = self.target.probs(raw_obs.detach().to(self.device, torch.float32))
        return p.to(raw_obs.device)

    def rollout_probs(self) -> TargetProbs:
        """S2C_target as a picklable numpy function for the rollout workers (frozen until the next sync)."""
        weights = self._target_np if self._target_np is not None else self.target.numpy_weights()
        return TargetProbs(weights)

    def augment(self, policy_obs: torch.Tensor, raw_obs: torch.Tensor | None = None) -> torch.Tensor:
        """[policy_obs, S2C_target(raw_obs)]; the policy may see normalised obs while S2C sees raw ones."""
        p = self.probs(policy_obs if raw_obs is None else raw_obs)
        return torch.cat([policy_obs, p.to(policy_obs.device, policy_obs.dtype)], dim=-1)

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
            self.heldout.add(obs, bins)
        else:
            self.buffer.add(obs, bins)

    def update(self) -> dict[str, float]:
        """One S2C training round (`updates_per_epoch` minibatch steps), target copy every K rounds.

        Returns held-out `loss`, `accuracy`, `ece` and `majority_accuracy` (NaN while the held-out buffer is
        empty), the mean minibatch `train_loss` (NaN when not trained), `buffer_size`, `heldout_size`,
        `trained` and `target_updated` (0/1).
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
                loss = self.model.nll_loss(torch.from_numpy(obs).to(self.device),
                                           torch.from_numpy(bins).to(self.device))
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                self.optimizer.step()
                total += float(loss.detach())
            train_loss = total / cfg.updates_per_epoch
            self.trained_rounds += 1
            if self.trained_rounds % cfg.target_update_period == 0:
                self._sync_target()
                target_updated = True
        out = self.evaluate()
        out.update(train_loss=train_loss, buffer_size=float(len(self.buffer)), heldout_size=float(len(self.heldout)),
                   trained=float(trained), target_updated=float(target_updated))
        return out

    def evaluate(self) -> dict[str, float]:
        """Held-out NLL, top-1 accuracy, ECE of the online model, and the accuracy of always guessing the
        most frequent held-out bin (the bar a useful model must clear)."""
        nan = float("nan")
        if len(self.heldout) == 0:
            return {"loss": nan, "accuracy": nan, "ece": nan, "majority_accuracy": nan}
        obs, bins = self.heldout.arrays()
        self.model.eval()
        chunks = []
        with torch.no_grad():
            for i in range(0, obs.shape[0], _EVAL_CHUNK):
                x = torch.from_numpy(obs[i:i + _EVAL_CHUNK]).to(self.device)
                chunks.append(torch.log_softmax(self.model(x), dim=-1).cpu().numpy())
        log_p = np.concatenate(chunks).astype(np.float64)
        p = np.exp(log_p)
        counts = np.bincount(bins, minlength=self.extra_dim)
        return {"loss": float(-np.mean(log_p[np.arange(bins.size), bins])),
                "accuracy": top1_accuracy(p, bins),
                "ece": expected_calibration_error(p, bins),
                "majority_accuracy": float(counts.max() / bins.size)}

    def state_dict(self, include_buffers: bool = True) -> dict:
        """Plain tensors/ints/strings (loads with torch.load(weights_only=True)); with buffers it resumes
        training exactly, without them it is enough to run a trained policy."""
        state = {"version": STATE_VERSION, "obs_dim": self.obs_dim, "seed": self.seed,
                 "config": json.dumps(dataclasses.asdict(self.config)),
                 "model": self.model.state_dict(), "target": self.target.state_dict(),
                 "optimizer": self.optimizer.state_dict(), "rounds": self.rounds,
                 "trained_rounds": self.trained_rounds, "episodes_added": self.episodes_added,
                 "rng": json.dumps(self._rng.bit_generator.state)}
        if include_buffers:
            state["buffer"] = self.buffer.state_dict()
            state["heldout"] = self.heldout.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore from `state_dict()`; buffers are restored when present, else left empty."""
        if state.get("version") != STATE_VERSION:
            raise ValueError(f"SRPLAugmenter.load_state_dict: version {state.get('version')!r} "
                             f"is not {STATE_VERSION}")
        if int(state["obs_dim"]) != self.obs_dim:
            raise ValueError(f"SRPLAugmenter.load_state_dict: obs_dim {state['obs_dim']} does not match "
                             f"{self.obs_dim}")
        saved = S2CConfig(**json.loads(state["config"]))
        if (saved.n_bins, saved.hidden) != (self.config.n_bins, self.config.hidden):
            raise ValueError(f"SRPLAugmenter.load_state_dict: saved model has {saved.n_bins} bins and hidden "
                             f"{saved.hidden}, this one {self.config.n_bins} and {self.config.hidden}")
        self.model.load_state_dict(state["model"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rounds = int(state["rounds"])
        self.trained_rounds = int(state["trained_rounds"])
        self.episodes_added = int(state["episodes_added"])
        self._rng.bit_generator.state = json.loads(state["rng"])
        self.buffer = LabelBuffer(self.config.buffer_size, self.obs_dim)
        self.heldout = LabelBuffer(self.config.heldout_size, self.obs_dim)
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
        if "heldout" in state:
            self.heldout.load_state_dict(state["heldout"])
        self.target.eval()
        self._target_np = self.target.numpy_weights() if self.device.type == "cpu" else None

    @classmethod
    def from_state_dict(cls, state: dict, device: str = "cpu") -> SRPLAugmenter:
        """Rebuild an augmenter (config, seed, obs_dim from the checkpoint) for evaluation or resuming."""
        config = S2CConfig(**json.loads(state["config"]))
        aug = cls(int(state["obs_dim"]), config, int(state["seed"]), device)
        aug.load_state_dict(state)
        return aug
