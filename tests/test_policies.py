"""MetaPolicy with a mean network that is not a plain MLP: the ``vmap`` path of the batched evaluation, and MAML on it."""

import torch as th
from torch import nn

from sb3_meta import MAML
from sb3_meta.maml.policies import MetaPolicy
from tests.conftest import SMALL, small_env


class LayerNormPolicy(MetaPolicy):
    """A MetaPolicy whose first hidden layer is followed by a LayerNorm: a module with parameters of its own, so the
    batched evaluation cannot use the batched matrix products of a plain MLP, nor the outer step its analytic curvature."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.mean_net.insert(1, nn.LayerNorm(self.mean_net[0].out_features))


def test_batched_distribution_params_of_a_layer_norm_policy_are_the_per_task_ones():
    env = small_env()
    policy = LayerNormPolicy(env.observation_space, env.action_space, net_arch=[8, 8])
    assert "mean_net.1.weight" in policy.meta_parameters() and policy.curvature_plan() is None
    generator = th.Generator().manual_seed(0)
    # Every task its own parameters (the LayerNorm's too), so that a path mixing up the tasks' parameters fails.
    params = {
        name: value.detach() + 0.3 * th.randn((3, *value.shape), generator=generator)
        for name, value in policy.meta_parameters().items()
    }
    obs = th.randn(3, 4, 5, 2, generator=generator)  # [n_tasks, n_episodes, horizon, obs_dim]
    mean, log_std = policy.distribution_params(params, obs, batched=True)
    assert mean.shape == (3, 4, 5, 2) and log_std.shape == (3, 1, 1, 2)
    for task in range(3):
        task_mean, task_log_std = policy.distribution_params({k: v[task] for k, v in params.items()}, obs[task])
        th.testing.assert_close(mean[task], task_mean)
        th.testing.assert_close(log_std[task].reshape(-1), task_log_std)
    assert not th.allclose(mean[0], policy.distribution_params({k: v[1] for k, v in params.items()}, obs[0])[0])


def test_maml_trains_a_layer_norm_policy_with_the_autograd_curvature():
    # On this 8-unit net, CG with the default damping of 1e-5 amplifies rounding so much that whether the line search
    # accepts a step depends on the summation order of the loss's backward pass; 0.1 makes the step well posed.
    kwargs = {**SMALL, "cg_damping": 0.1}
    model = MAML(LayerNormPolicy, small_env(), seed=0, device="cpu", policy_kwargs={"net_arch": [8]}, **kwargs)
    assert isinstance(model.policy, LayerNormPolicy) and model.policy.curvature_plan() is None
    before = {name: value.clone() for name, value in model.policy.state_dict().items()}
    model.learn(1)
    assert model.n_iterations == 1
    after = model.policy.state_dict()
    assert all(th.isfinite(value).all() for value in after.values())
    # The outer step moves the LayerNorm's parameters too: the meta-gradient reaches them through the vmap path.
    for name in ("mean_net.0.weight", "mean_net.1.weight", "mean_net.1.bias", "log_std"):
        assert not th.equal(before[name], after[name]), name
