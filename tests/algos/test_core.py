"""Exact tests of the on-policy core against hand computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal

from srpl_sumo.algos.core import (
    GaussianActor,
    Lagrange,
    PIDLagrange,
    RolloutBuffer,
    RolloutPolicy,
    RunningNormalizer,
    backtracking_line_search,
    clipped_surrogate_loss,
    collect_segment,
    compute_gae,
    conjugate_gradient,
    fisher_vector_product,
    flat_params,
    mean_kl,
    ppo_kl,
)
from srpl_sumo.algos.core.rollout import SegmentJob
from srpl_sumo.algos.cpo import cpo_case, cpo_direction

G, L = 0.9, 0.8


def _fill(buf: RolloutBuffer, rewards, values, terminated, truncated, final_values) -> None:
    for t in range(len(rewards)):
        buf.add(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1), [rewards[t]], [2 * rewards[t]], [values[t]],
                [values[t]], [terminated[t]], [truncated[t]], [final_values[t]], [final_values[t]])


def test_gae_rollout_end_bootstraps_from_last_value():
    r, v, last = [1.0, 2.0, 3.0], [0.5, 0.4, 0.3], 0.7
    buf = RolloutBuffer(3, 1, 1, 1)
    _fill(buf, r, v, [False] * 3, [False] * 3, [0.0] * 3)
    buf.finish(np.array([last]), np.array([last]), G, L, L)
    d2 = 3.0 + G * 0.7 - 0.3
    d1 = 2.0 + G * 0.3 - 0.4
    d0 = 1.0 + G * 0.4 - 0.5
    a2 = d2
    a1 = d1 + G * L * a2
    a0 = d0 + G * L * a1
    np.testing.assert_allclose(buf.adv_r[:, 0], [a0, a1, a2], rtol=1e-12)
    np.testing.assert_allclose(buf.target_r[:, 0], np.array([a0, a1, a2]) + v, rtol=1e-12)


def test_gae_termination_bootstraps_zero_and_cuts_the_trace():
    r, v = [1.0, 2.0, 3.0], [0.5, 0.4, 0.3]
    buf = RolloutBuffer(3, 1, 1, 1)
    _fill(buf, r, v, [False, True, False], [False] * 3, [99.0] * 3)
    buf.finish(np.array([0.7]), np.array([0.7]), G, L, L)
    a2 = 3.0 + G * 0.7 - 0.3
    a1 = 2.0 + G * 0.0 - 0.4  # terminated: no bootstrap, no trace from step 2 (new episode)
    a0 = (1.0 + G * 0.4 - 0.5) + G * L * a1
    np.testing.assert_allclose(buf.adv_r[:, 0], [a0, a1, a2], rtol=1e-12)


def test_gae_truncation_bootstraps_from_final_observation():
    r, v = [1.0, 2.0, 3.0], [0.5, 0.4, 0.3]
    buf = RolloutBuffer(3, 1, 1, 1)
    _fill(buf, r, v, [False] * 3, [False, True, False], [0.0, 1.5, 0.0])
    buf.finish(np.array([0.7]), np.array([0.7]), G, L, L)
    a2 = 3.0 + G * 0.7 - 0.3
    a1 = 2.0 + G * 1.5 - 0.4  # V(final obs) = 1.5, not V(reset obs) = 0.3
    a0 = (1.0 + G * 0.4 - 0.5) + G * L * a1
    np.testing.assert_allclose(buf.adv_r[:, 0], [a0, a1, a2], rtol=1e-12)
    # the cost uses the same rule with its own lambda; costs here are 2 * rewards
    buf2 = RolloutBuffer(3, 1, 1, 1)
    _fill(buf2, r, v, [False] * 3, [False, True, False], [0.0, 1.5, 0.0])
    buf2.finish(np.array([0.7]), np.array([0.7]), G, L, 0.5)
    c1 = 4.0 + G * 1.5 - 0.4
    c0 = (2.0 + G * 0.4 - 0.5) + G * 0.5 * c1
    np.testing.assert_allclose(buf2.adv_c[:2, 0], [c0, c1], rtol=1e-12)


def test_gae_independent_per_env_and_batch_normalisation():
    rng = np.random.default_rng(0)
    rewards, values = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    nxt = np.concatenate([values[1:], rng.normal(size=(1, 3))])
    ends = np.zeros((5, 3), bool)
    adv, _ = compute_gae(rewards, values, nxt, ends, G, L)
    for j in range(3):
        a1, _ = compute_gae(rewards[:, j:j + 1], values[:, j:j + 1], nxt[:, j:j + 1], ends[:, j:j + 1], G, L)
        np.testing.assert_allclose(adv[:, j], a1[:, 0])
    buf = RolloutBuffer(5, 3, 1, 1)
    buf.adv_r, buf.adv_c, buf.target_r, buf.target_c = adv, adv.copy(), adv, adv
    batch = buf.batch()
    assert abs(float(batch.adv_r.mean())) < 1e-6 and abs(float(batch.adv_r.std(unbiased=False)) - 1) < 1e-5
    assert abs(float(batch.adv_c.mean())) < 1e-6
    np.testing.assert_allclose(batch.adv_c.numpy(), (adv - adv.mean()).reshape(-1), rtol=1e-5, atol=1e-6)


def test_lagrange_is_one_adam_step_per_epoch_then_clamped():
    d, lr, multiplier0 = 1.0, 0.1, 0.05
    lag = Lagrange(d, lambda_init=multiplier0, lambda_lr=lr)
    jcs = [3.0, 2.0] + [0.0] * 12
    m = v = 0.0
    multiplier = multiplier0
    for k, jc in enumerate(jcs, start=1):
        grad = -(jc - d)  # d/dlambda of -lambda (Jc - d)
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad ** 2
        multiplier = multiplier - lr * (m / (1 - 0.9 ** k)) / (math.sqrt(v / (1 - 0.999 ** k)) + 1e-8)
        multiplier = max(multiplier, 0.0)
        assert lag.update(jc) == pytest.approx(multiplier, abs=1e-6)
    assert lag.value == 0.0  # driven to the clamp by the satisfied constraint


def test_pid_lagrange_on_a_given_jc_sequence():
    d, kp, ki, kd, delay = 1.0, 0.5, 0.2, 0.3, 2
    pid = PIDLagrange(d, kp=kp, ki=ki, kd=kd, d_delay=delay, alpha_p=0.5, alpha_d=0.5, i_init=0.1)
    i, p, dema, hist = 0.1, 0.0, 0.0, [0.0]
    for jc in [3.0, 5.0, 1.0, 0.0, 0.0]:
        delta = jc - d
        i = max(0.0, i + ki * delta)
        p = 0.5 * p + 0.5 * delta
        dema = 0.5 * dema + 0.5 * jc
        deriv = max(0.0, dema - hist[0])
        expected = max(0.0, kp * p + i + kd * deriv)
        hist = (hist + [dema])[-delay:]
        assert pid.update(jc) == pytest.approx(expected, rel=1e-12)
    # by hand for the first step: I = 0.1 + 0.2*2 = 0.5, P = 1, D_ema = 1.5, D = 1.5 -> 0.5 + 0.5 + 0.45
    pid2 = PIDLagrange(d, kp=kp, ki=ki, kd=kd, d_delay=delay, alpha_p=0.5, alpha_d=0.5, i_init=0.1)
    assert pid2.update(3.0) == pytest.approx(1.45)
    state = pid.state_dict()
    pid3 = PIDLagrange(d, kp=kp, ki=ki, kd=kd, d_delay=delay, alpha_p=0.5, alpha_d=0.5)
    pid3.load_state_dict(state)
    assert pid3.update(2.0) == pid.update(2.0)


def test_conjugate_gradient_matches_direct_solve():
    rng = np.random.default_rng(1)
    m = rng.normal(size=(12, 12))
    a = torch.tensor(m @ m.T + 12 * np.eye(12))
    b = torch.tensor(rng.normal(size=12))
    x = conjugate_gradient(lambda v: a @ v, b, iters=30, residual_tol=1e-20, eps=0.0)
    np.testing.assert_allclose(x.numpy(), np.linalg.solve(a.numpy(), b.numpy()), rtol=1e-6, atol=1e-9)
    # OmniSafe's eps = 1e-6 in both denominators: within 1e-4 of the solve here, after its 15 iterations
    x15 = conjugate_gradient(lambda v: a @ v, b, iters=15)
    np.testing.assert_allclose(x15.numpy(), np.linalg.solve(a.numpy(), b.numpy()), rtol=1e-3, atol=1e-4)


def test_fisher_vector_product_equals_explicit_hessian_of_kl_plus_damping():
    torch.manual_seed(0)
    actor = GaussianActor(3, 2, (4,)).double()
    obs = torch.randn(7, 3, dtype=torch.float64)
    theta0 = flat_params(actor).clone()
    with torch.no_grad():
        d0 = actor(obs)
    old = Normal(d0.loc.clone(), d0.scale.clone())

    # explicit Hessian of theta -> mean KL(old || pi_theta) via functional_call
    names = [n for n, _ in actor.named_parameters()]
    shapes = [p.shape for p in actor.parameters()]

    def kl_of_flat(flat):
        params, off = {}, 0
        for n, s in zip(names, shapes):
            k = int(np.prod(s))
            params[n] = flat[off:off + k].view(s)
            off += k
        dist = torch.func.functional_call(actor, params, (obs,))
        return mean_kl(old, dist)

    hess = torch.autograd.functional.hessian(kl_of_flat, theta0)
    v = torch.randn(theta0.numel(), dtype=torch.float64)
    fvp = fisher_vector_product(actor, obs, damping=0.1)
    np.testing.assert_allclose(fvp(v).numpy(), (hess @ v + 0.1 * v).numpy(), rtol=1e-8, atol=1e-10)


def test_kl_statistics():
    old = Normal(torch.tensor([[0.0, 1.0]]), torch.tensor([[1.0, 2.0]]))
    new = Normal(torch.tensor([[0.5, 1.0]]), torch.tensor([[1.0, 1.0]]))
    per_dim = [0.125, math.log(1 / 2) + 4 / 2 - 0.5]  # log(s2/s1) + (s1^2 + dmu^2) / (2 s2^2) - 1/2
    assert ppo_kl(old, new) == pytest.approx(sum(per_dim))
    assert float(mean_kl(old, new)) == pytest.approx(sum(per_dim) / 2)


def test_clipped_surrogate_by_hand():
    logp_old = torch.zeros(3)
    logp_new = torch.log(torch.tensor([1.5, 0.5, 1.1]))
    adv = torch.tensor([1.0, -2.0, 3.0])
    # min(rho A, clip(rho) A): 1.5 -> 1.2*1 ; 0.5*(-2) = -1 vs 0.8*(-2) = -1.6 -> -1.6 ; 1.1*3
    expected = -(1.2 - 1.6 + 3.3) / 3
    assert float(clipped_surrogate_loss(logp_new, logp_old, adv, 0.2)) == pytest.approx(expected)


def test_line_search_accepts_first_try_that_passes_and_restores_parameters():
    actor = GaussianActor(2, 1, (3,))
    theta = flat_params(actor).clone()
    step = torch.ones_like(theta)
    tried = []

    def accept():
        frac = float((flat_params(actor) - theta)[0])
        tried.append(frac)
        return frac <= 0.65, {"frac": frac}

    accepted, k, info = backtracking_line_search(actor, step, accept, max_steps=10, decay=0.8)
    assert k == 3 and tried == pytest.approx([1.0, 0.8, 0.64])
    torch.testing.assert_close(accepted, 0.64 * step)
    torch.testing.assert_close(flat_params(actor), theta)  # caller applies the step

    none, k0, _ = backtracking_line_search(actor, step, lambda: (False, {}), max_steps=4, decay=0.5)
    assert k0 == 0 and float(none.abs().sum()) == 0.0
    torch.testing.assert_close(flat_params(actor), theta)


@pytest.mark.parametrize("b_norm_sq,c,B,case", [
    (1e-7, -0.5, 1.0, 4), (1.0, -0.5, -1.0, 3), (1.0, -0.5, 0.0, 2), (1.0, 0.0, 0.0, 1), (1.0, 2.0, 0.5, 1),
    (1.0, 2.0, -0.1, 0), (1e-7, 0.5, -1.0, 0),
])
def test_cpo_case_selection(b_norm_sq, c, B, case):
    assert cpo_case(b_norm_sq, c, B) == case


def test_cpo_direction_on_constructed_problems():
    delta = 0.01
    eye = torch.eye(2, dtype=torch.float64)  # F = I so x = g, p = b
    g = torch.tensor([1.0, 0.0], dtype=torch.float64)
    q = float(g @ g)
    # case 3: safe and the whole trust region satisfies the constraint -> plain TRPO step
    b = torch.tensor([0.0, 1.0], dtype=torch.float64)
    sol = cpo_direction(eye @ g, eye @ b, g, b, q, c=-1.0, target_kl=delta)
    assert sol.case == 3
    torch.testing.assert_close(sol.direction, math.sqrt(2 * delta / q) * g)
    # case 4: no cost gradient and satisfied constraint
    b0 = torch.zeros(2, dtype=torch.float64)
    assert cpo_direction(g, b0, g, b0, q, c=-1.0, target_kl=delta).case == 4
    # case 0: violated beyond the trust region -> recovery step along -p
    sol0 = cpo_direction(g, b, g, b, q, c=1.0, target_kl=delta)
    assert sol0.case == 0
    torch.testing.assert_close(sol0.direction, -math.sqrt(2 * delta / 1.0) * b)
    # cases 1 (violated) and 2 (satisfied, but the TRPO step would violate): with F = I the best step of
    # {c + b.step <= 0, |step|^2 <= 2 delta} lies where the line b.step = -c meets the circle:
    # step = -c b + t b_perp, t = +-sqrt(2 delta - c^2) (b unit); take the t with the larger g.step
    b1 = torch.tensor([1.0, 1.0], dtype=torch.float64) / math.sqrt(2)
    b_perp = torch.tensor([1.0, -1.0], dtype=torch.float64) / math.sqrt(2)
    for c, case in ((0.05, 1), (-0.05, 2)):
        sol1 = cpo_direction(g, b1, g, b1, q, c=c, target_kl=delta, direction="exact")
        assert sol1.case == case
        t = math.sqrt(2 * delta - c ** 2)
        best = max((-c * b1 + t * b_perp, -c * b1 - t * b_perp), key=lambda v: float(g @ v))
        torch.testing.assert_close(sol1.direction, best, rtol=1e-5, atol=1e-6)


def test_running_normaliser_matches_numpy_and_clips():
    rng = np.random.default_rng(2)
    data = rng.normal(3.0, 2.0, size=(300, 4))
    norm = RunningNormalizer(4, clip=5.0)
    for chunk in np.array_split(data, 7):
        norm.update(chunk)
    np.testing.assert_allclose(norm.mean, data.mean(0), rtol=1e-10)
    np.testing.assert_allclose(norm.var, data.var(0, ddof=1), rtol=1e-10)  # OmniSafe: the sample variance
    assert norm(np.full((1, 4), 1e6)).max() == 5.0
    other = RunningNormalizer(4)
    other.load_state_dict(norm.state_dict())
    np.testing.assert_array_equal(other(data[:5]), norm(data[:5]))


def _toy_policy(obs_dim: int = 3) -> RolloutPolicy:
    from srpl_sumo.algos.config import TrainConfig
    from srpl_sumo.algos.core.trainer import make_learner

    torch.manual_seed(0)
    learner = make_learner(TrainConfig(algo="ppo_lag", hidden_sizes=(8,)), obs_dim, 2)
    return RolloutPolicy(learner, RunningNormalizer(obs_dim))


def _job(policy: RolloutPolicy, steps: int, seed: int = 3) -> SegmentJob:
    noise = np.random.default_rng(seed).standard_normal((steps, 2)).astype(np.float32)
    return SegmentJob(policy, seed, noise, np.full(2, -1, np.float32), np.ones(2, np.float32), "toy")


def test_collect_segment_marks_episodes_and_bootstraps_truncations():
    from srpl_sumo.algos.toy_env import ToyHazardEnv

    policy = _toy_policy()
    job = _job(policy, 50)
    seg = collect_segment(ToyHazardEnv(max_steps=20), job)
    assert [(e.start, e.end, e.truncated) for e in seg.episodes] == [(0, 20, True), (20, 40, True)]
    np.testing.assert_array_equal(np.flatnonzero(seg.truncated), [19, 39])
    assert not seg.terminated.any()
    assert np.count_nonzero(seg.final_value_r) == 2 and seg.final_value_r[19] != 0.0
    assert seg.episodes[0].reward == pytest.approx(seg.reward[:20].sum())
    assert seg.episodes[1].metrics["length"] == 20.0
    # the actions are mean + std * the given noise, their log-probabilities those of N(mean, std)
    mean = policy.mean(seg.inputs)
    np.testing.assert_allclose(seg.act, mean + policy.std * job.noise, rtol=1e-6, atol=1e-6)
    ref = Normal(torch.as_tensor(mean), torch.as_tensor(policy.std)).log_prob(torch.as_tensor(seg.act)).sum(-1)
    np.testing.assert_allclose(seg.logp, ref.numpy(), rtol=1e-4, atol=1e-4)
    assert policy.normalizer.count == 0  # the segment normalises with its own copy
    again = collect_segment(ToyHazardEnv(max_steps=20), job)
    np.testing.assert_array_equal(again.inputs, seg.inputs)
    retry = collect_segment(ToyHazardEnv(max_steps=20), job, attempt=1)
    assert retry.seed == job.seed + 1_000_003


def test_collect_segment_names_a_missing_cost():
    import gymnasium as gym

    from srpl_sumo.algos.toy_env import ToyHazardEnv

    class NoCost(gym.Wrapper):
        def step(self, action):
            obs, r, term, trunc, info = self.env.step(action)
            return obs, r, term, trunc, {}

    with pytest.raises(ValueError, match=r"toy: info\['cost'\] missing or not a number at segment step 0"):
        collect_segment(NoCost(ToyHazardEnv()), _job(_toy_policy(), 5))


def test_critic_step_penalty_gradient_matches_autograd_of_the_penalised_loss():
    """The critic step adds 2 * coef * theta to the MSE gradient by hand; OmniSafe backpropagates
    MSE + coef * sum(theta^2). Same steps and same reported losses, up to float rounding."""
    from srpl_sumo.algos import TrainConfig
    from srpl_sumo.algos.core.networks import Critic, adam
    from srpl_sumo.algos.core.trainer import make_learner

    torch.manual_seed(0)
    learner = make_learner(TrainConfig(algo="ppo_lag", hidden_sizes=(32, 16), critic_norm_coef=0.05), 7, 2)
    critic = learner.reward_critic
    reference = Critic(7, (32, 16))
    reference.load_state_dict(critic.state_dict())
    initial = critic.net[0].weight.detach().clone()
    opt_ref = adam(reference.parameters(), 1e-3)
    opt = adam(critic.parameters(), 1e-3)
    g = torch.Generator().manual_seed(1)
    for _ in range(20):
        obs, target = torch.randn(16, 7, generator=g), 10 * torch.randn(16, generator=g)
        loss = learner._critic_step(critic, opt, obs, target)
        opt_ref.zero_grad()
        ref_loss = torch.nn.functional.mse_loss(reference(obs), target) + 0.05 * sum(p.pow(2).sum() for p in reference.parameters())
        ref_loss.backward()
        torch.nn.utils.clip_grad_norm_(reference.parameters(), learner.max_grad_norm)
        opt_ref.step()
        assert loss == pytest.approx(float(ref_loss), rel=1e-5)
    for p, q in zip(critic.parameters(), reference.parameters(), strict=True):
        torch.testing.assert_close(p, q, rtol=1e-5, atol=1e-6)
    assert not torch.equal(critic.net[0].weight, initial)  # it did train
