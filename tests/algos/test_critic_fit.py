import torch

from mixgail.algos.critic_fit import explained_variance, fit_critic
from mixgail.nets.critic import MultiHeadCritic


def test_fit_critic_regresses_every_head():
    torch.manual_seed(0)
    critic = MultiHeadCritic(2, ["gail", "cor"], hidden=(32, 32))
    obs = torch.randn(2048, 2)
    returns = {"gail": 3.0 * obs[:, 0] - obs[:, 1], "cor": torch.sigmoid(obs[:, 1])}
    opt = torch.optim.Adam(critic.parameters(), lr=3e-3)
    first = fit_critic(critic, obs, returns, opt, epochs=1, minibatch_size=128)
    stats = fit_critic(critic, obs, returns, opt, epochs=20, minibatch_size=128)
    now = fit_critic(critic, obs, returns, opt, epochs=0, minibatch_size=128)  # evaluate only
    for name in ("gail", "cor"):
        assert stats[f"critic/{name}/loss"] < first[f"critic/{name}/loss"]
        # explained_var is of the predictions before a call's fitting
        assert now[f"critic/{name}/explained_var"] > 0.9
        assert now[f"critic/{name}/loss"] == stats[f"critic/{name}/loss"]


def test_explained_variance():
    y = torch.tensor([1.0, 2.0, 3.0, 4.0])
    assert explained_variance(y, y) == 1.0
    assert abs(explained_variance(torch.full((4,), 2.5), y)) < 1e-7
