"""Issue 38: OmniSafe 0.5.0's own P3O update against this project's two P3O forms on the same first rollout.

A toy-env rollout (2,000 steps over 4 envs, [32, 32] networks, Jc 3.65) is dumped by
`benchmarks/learning/p3o_first_update.py`'s `FirstRolloutDump` and handed to OmniSafe's `P3O._update()` in the
OmniSafe peer venv (`benchmarks/peers/omnisafe_peer/p3o_update.py`). Skips where the peer venv is absent (peer
venvs are optional: `benchmarks/peers/omnisafe_peer/setup.sh`).

- Full-batch minibatches: the two libraries' shuffles then only reorder the sums, so OmniSafe's updated actor must
  equal the project's OmniSafe form to float rounding, and must not equal the published form's.
- OmniSafe's minibatch size (64): replayed in OmniSafe's own minibatch order (`replay_update(order=...)`) the
  project's OmniSafe form must again give OmniSafe's weights, at d = 1 and at a d where the ReLU gates. In each
  library's own shuffle only the regime is compared: both pass the KL target within a pass or two and stop
  early; the published form's ten passes stay below it and move the policy less than either.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import torch

from srpl_sumo.algos import TOY_ENV_ID, TrainConfig
from srpl_sumo.algos.core.trainer import Trainer
from srpl_sumo.utils.peers import find_peer_python

ROOT = Path(__file__).resolve().parents[2]
PEER = find_peer_python("omnisafe")
pytestmark = pytest.mark.skipif(PEER is None, reason="OmniSafe peer venv absent (benchmarks/peers/omnisafe_peer/"
                                                     "setup.sh .peers/omnisafe, or SRPL_OMNISAFE_PYTHON)")
STEPS, COST_LIMIT, TARGET_KL = 2000, 1.0, 0.02
GATE_LIMIT = 3.7
"""A d just above this rollout's Jc (3.65: the toy env, seed 0, 2,000 steps over 4 envs)."""
WEIGHT_TOLERANCE = 1e-6
"""Max |diff| of any actor parameter after OmniSafe's and the project's updates on the same samples in the same
order (10 full-batch Adam steps, or 32 minibatch steps, lr 3e-4). What differs is float32 rounding only: the
summation order of a shuffled full batch, fused against unfused Adam, the torch build (2.13 here, 2.14 in the
peer), ~1e-7 relative per gradient; Adam turns a relative gradient error e into a step error of about lr * e, so
the weights agree to ~1e-8 (3e-8 measured here; 1.9e-7 on the real 20,000-sample rollout after 313 steps of a
[512, 256, 128] actor that moved 0.036). A different cost term (the published form, checked below) moves some
parameter by O(lr) = 3e-4 per step, hundreds of times the tolerance."""


def _script():
    spec = importlib.util.spec_from_file_location("p3o_first_update_peer_test",
                                                  ROOT / "benchmarks" / "learning" / "p3o_first_update.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def script():
    return _script()


def _dump(script, tmp: Path, minibatch_size: int, cost_limit: float = COST_LIMIT) -> Path:
    """Train one epoch of P3O (OmniSafe form) on the toy env and dump its first update; the rollout itself depends
    on neither the minibatch size nor d (same seed, same initial weights), only the update does."""
    cfg = TrainConfig(algo="p3o", env_id=TOY_ENV_ID, total_steps=STEPS, steps_per_epoch=STEPS, num_envs=4, seed=0,
                      hidden_sizes=(32, 32), cost_limit=cost_limit,
                      algo_config={"form": "omnisafe", "minibatch_size": minibatch_size, "target_kl": TARGET_KL})
    name = f"mb{minibatch_size}-d{cost_limit:g}"
    trainer = Trainer(cfg, tmp / f"run-{name}", progress=False)
    dump = script.FirstRolloutDump(trainer, tmp / f"rollout-{name}.pt")
    trainer.run()
    assert dump.done
    return dump.path


def test_full_batch_omnisafe_update_equals_the_projects_omnisafe_form(script, tmp_path):
    path = _dump(script, tmp_path, STEPS)
    rollout = script.load_rollout(path)
    assert rollout["jc"] > COST_LIMIT + 1.0, f"Jc {rollout['jc']:.2f}: the toy rollout must violate d"
    omni = script.run_omnisafe_peer(path, tmp_path / "omni.json", PEER)
    assert omni["omnisafe_version"] == "0.5.0"
    assert omni["logp_max_abs_diff"] <= 1e-6, "the initial actors differ: the layer map is wrong"
    assert omni["jc_used"] == pytest.approx(rollout["jc"], rel=1e-6)
    assert max(omni["adv_max_abs_diff_vs_project"].values()) <= 1e-5, "advantage normalisation differs"
    assert omni["passes"] == rollout["info"]["charts/update_passes"] and omni["actor_steps"] == omni["passes"]
    assert omni["actor_moved"] > 100 * WEIGHT_TOLERANCE, "the update did not move the actor"
    assert omni["actor_max_abs_diff_vs_project"] <= WEIGHT_TOLERANCE
    assert omni["kl"] == pytest.approx(rollout["info"]["charts/kl"], rel=1e-4)
    # the control: the published form's update of the same rollout is not OmniSafe's
    published = script.replay_update(rollout, "published")
    apart = max(float((published["actor_after"][k] - v).abs().max()) for k, v in rollout["actor_after"].items())
    assert apart > 30 * WEIGHT_TOLERANCE, f"the published form's actor is within {apart:.1e} of the OmniSafe form's"


@pytest.mark.parametrize("cost_limit", [COST_LIMIT, GATE_LIMIT])
def test_in_omnisafes_minibatch_order_the_projects_omnisafe_form_is_omnisafes_update(script, tmp_path, cost_limit):
    """d = 1: the penalty is on in every step. d = GATE_LIMIT, just above Jc: the ReLU switches the penalty on and off
    from minibatch to minibatch, so Jc, d and the gate enter the comparison, not only the ratio term's gradient."""
    path = _dump(script, tmp_path, 64, cost_limit)
    rollout = script.load_rollout(path)
    omni = script.run_omnisafe_peer(path, tmp_path / "omni.json", PEER)
    if cost_limit == GATE_LIMIT:
        assert rollout["jc"] < GATE_LIMIT and 0 < omni["penalty_off_steps"] < omni["actor_steps"], omni
    else:
        assert omni["penalty_off_steps"] == 0, omni
    peer = torch.load(omni["tensors"], map_location="cpu", weights_only=True)
    aligned = script.replay_update(rollout, "omnisafe", order=peer["minibatch_order"])
    assert aligned["actor_steps"] == omni["actor_steps"] and aligned["charts/kl"] == pytest.approx(omni["kl"], rel=1e-4)
    assert script.max_abs_diff(aligned["actor_after"], peer["actor_after"]) <= WEIGHT_TOLERANCE


def test_with_minibatches_omnisafe_runs_past_the_kl_target_and_the_published_form_does_not(script, tmp_path):
    path = _dump(script, tmp_path, 64)
    rollout = script.load_rollout(path)
    omni = script.run_omnisafe_peer(path, tmp_path / "omni.json", PEER)
    ours = rollout["info"]
    published = script.replay_update(rollout, "published")
    assert omni["kl"] > TARGET_KL and omni["passes"] < 10, omni
    assert ours["charts/kl"] > TARGET_KL and ours["charts/update_passes"] < 10, ours
    assert published["charts/kl"] < TARGET_KL and published["charts/update_passes"] == 10, published
    # all ten published passes (320 actor steps) move the policy less than OmniSafe's form does in its one or two;
    # per actor step 17 to 26 times less here (the shuffle decides whether the OmniSafe form stops after 1 pass or 2)
    assert published["charts/kl"] < min(omni["kl"], ours["charts/kl"])
    ours_steps = ours["charts/update_passes"] * -(-STEPS // 64)
    per_step = published["charts/kl"] / published["actor_steps"]
    assert 5 * per_step < min(omni["kl"] / omni["actor_steps"], ours["charts/kl"] / ours_steps)
