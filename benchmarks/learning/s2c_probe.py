"""How good is a finished run's S2C, and what would change it: probes on the checkpoint's own buffers.

For each checkpoint (an SRPL run's `checkpoints/last.pt`, which keeps the S2C buffers) it prints, on the
held-out states (every 10th episode, the newest 10,000 states):
- `SRPLAugmenter.evaluate()`: accuracy vs the majority bin, ECE, AUROC of P(violation within H_s), skill;
- label shift: the training buffer draws bins by their frequency over the whole run (`seen`), the held-out
  states follow the current policy. Re-weighting the model's output to the current frequencies (estimated on
  the older half of the held-out states, scored on the newer half) shows what that mismatch costs;
- where the accuracy margin over the majority bin comes from, by the true steps-to-cost (states won, lost);
- `--fit N`: N more minibatch steps of the online model on its own buffer (does more S2C training help?).

    python benchmarks/learning/s2c_probe.py RUN/checkpoints/last.pt [...] [--fit 3000]
"""

from __future__ import annotations

import argparse
import copy
import itertools
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from srpl_sumo.algos import load_policy
from srpl_sumo.srpl import SRPLAugmenter, top1_accuracy, violation_auroc


def load_augmenter(path: Path) -> SRPLAugmenter:
    """The checkpoint's S2C with its buffers and the normaliser it reads through (as `load_policy` builds it)."""
    aug = load_policy(path).augmenter
    if aug is None:
        raise SystemExit(f"{path}: augmenter: not an SRPL checkpoint")
    return aug


def scores(log_p: np.ndarray, bins: np.ndarray) -> str:
    p = np.exp(log_p)
    nll = float(-np.mean(log_p[np.arange(bins.size), bins]))
    return f"accuracy {top1_accuracy(p, bins):.4f}, NLL {nll:.3f}, AUROC {violation_auroc(p, bins):.3f}"


def log_probs(model: torch.nn.Module, x: torch.Tensor) -> np.ndarray:
    with torch.no_grad():
        return torch.log_softmax(model(x), -1).numpy().astype(np.float64)


def print_margin_sources(aug: SRPLAugmenter, raw: np.ndarray, bins: np.ndarray) -> None:
    """Where top-1 accuracy gains and loses against always guessing the majority bin, by the true steps-to-cost:
    a state of a near bin counts only if the model names its exact bin (b = bin_size steps wide)."""
    nb, size = aug.extra_dim, aug.config.bin_size
    majority = int(np.bincount(bins, minlength=nb).argmax())
    x = torch.from_numpy(aug.s2c_inputs(raw))
    edges = sorted({0, 1, min(3, nb - 1), min(10, nb - 1), nb - 1, nb})
    for name, model in (("target", aug.target), ("online", aug.model)):
        pred = log_probs(model, x).argmax(axis=1)
        right, guess = pred == bins, bins == majority
        parts = []
        for lo, hi in itertools.pairwise(edges):
            sel = (bins >= lo) & (bins < hi)
            steps = f"{lo * size}-{hi * size - 1}" if hi < nb else f">={lo * size}"
            parts.append(f"steps {steps}: {int(sel.sum())} states, +{int((right & ~guess & sel).sum())} "
                         f"-{int((~right & guess & sel).sum())}")
        print(f"  {name} vs the majority bin ({majority}), states won + / lost - by true steps-to-cost: "
              + "; ".join(parts) + f"; net {int(right.sum() - guess.sum()):+d} of {bins.size}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoints", type=Path, nargs="+")
    p.add_argument("--fit", type=int, default=0, help="extra minibatch steps of the online model (0: none)")
    args = p.parse_args()
    torch.set_num_threads(1)
    for path in args.checkpoints:
        aug = load_augmenter(path)
        d = aug.evaluate()
        print(f"{path}")
        print("  evaluate(): " + ", ".join(f"{k} {v:.3f}" for k, v in d.items()))
        raw, bins = aug.heldout.arrays()
        n, nb = bins.size, aug.extra_dim
        print_margin_sources(aug, raw, bins)
        older, newer = slice(0, n // 2), slice(n // 2, n)
        x = torch.from_numpy(aug.s2c_inputs(raw[newer]))
        y = bins[newer]
        seen = aug.buffer.seen if hasattr(aug.buffer, "seen") else np.bincount(aug.buffer.arrays()[1], minlength=nb)
        train_prior = np.maximum(seen / seen.sum(), 1e-12)
        recent = np.bincount(bins[older], minlength=nb)
        recent_prior = (recent + 1.0) / (recent.sum() + nb)
        shift = np.log(recent_prior) - np.log(train_prior)
        print(f"  newer half of held-out ({y.size} states): majority bin {np.mean(y == recent.argmax()):.4f} "
              f"(bin {recent.argmax()}); training-buffer share of that bin {train_prior[recent.argmax()]:.3f}, "
              f"held-out older half {recent_prior[recent.argmax()]:.3f}")
        for name, model in (("online", aug.model), ("target", aug.target)):
            lp = log_probs(model, x)
            adj = lp + shift
            adj -= np.log(np.exp(adj).sum(axis=1, keepdims=True))
            print(f"  {name}: {scores(lp, y)} | re-weighted to current frequencies: {scores(adj, y)}")
        if args.fit > 0:
            model = copy.deepcopy(aug.model)
            opt = torch.optim.Adam(model.parameters(), lr=aug.config.lr)
            rng = np.random.default_rng(0)
            for step in range(1, args.fit + 1):
                obs, b = aug.buffer.sample(aug.config.batch_size, rng)
                loss = model.nll_loss(torch.from_numpy(aug.s2c_inputs(obs)), torch.from_numpy(b))
                opt.zero_grad()
                loss.backward()
                opt.step()
                if step % max(args.fit // 3, 1) == 0 or step == args.fit:
                    print(f"  online + {step} steps: {scores(log_probs(model, x), y)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
