"""The roomnav study's config: BRM's sub-policy trained in the MJX houses, its prior and noise, the LSTM controller,
and the evaluation grid of horizons H and exploration steps N."""

import dataclasses

from jaxnav.algos.on_policy import ALGOS, Budget, Learning
from jaxnav.config import option
from jaxnav.nn.actor_critic import Network
from jaxnav.splits import Houses
from jaxnav.tasks.roomnav import brm

PRIORS = ("mle", "explore")


@dataclasses.dataclass(frozen=True)
class Controller:
  """The LSTM controller baseline (BRM §5.4, appendix D): 50 hidden units over (s_s, B, last sub-task, target),
  trained by A2C with −0.1 a proposed sub-task and +2 on success.

  Its own learner, not the shared `Learning`: one update per batch of whole episodes, returns over proposed
  sub-tasks with these rewards, no value head or PPO epochs; its fields carry a `controller_` prefix because flags
  are flat and the sub-policy's `Learning` already owns --lr, --gamma and --entropy."""

  controller_hidden: int = option(50, "LSTM controller: hidden units", min=1)
  controller_updates: int = option(25, "LSTM controller: A2C updates, each on a batch of whole episodes", min=1)
  controller_envs: int = option(32, "LSTM controller: episodes per update (appendix D: batch 32)", min=1)
  controller_horizon: int = option(300, "LSTM controller: episode limit in training (env steps)", min=1)
  controller_lr: float = option(1e-3, "LSTM controller: Adam learning rate")
  controller_entropy: float = option(0.01, "LSTM controller: entropy bonus")
  controller_gamma: float = option(0.99, "LSTM controller: discount per proposed sub-task")
  subtask_penalty: float = option(0.1, "LSTM controller: reward −this for every sub-task it proposes")
  success_bonus: float = option(2.0, "LSTM controller: reward on reaching the target")


@dataclasses.dataclass(frozen=True)
class RoomNavConfig(Houses, Budget):
  """RoomNav (BRM): a target-room-conditioned sub-policy trained by the project's actor-critic; BRM's graph prior
  learnt from training houses, its noise searched on validation houses; random, the pure sub-policy, BRM and the
  LSTM controller scored on unseen houses for every H and N."""

  algo: str = option("ppo", "the sub-policy's actor-critic algorithm", choices=ALGOS)
  seeds: int = option(
    1, "independent sub-policies (and controllers), trained in one program (the sub-policies in turn on a CPU)", min=1
  )
  envs: int = option(128, "auto-resetting envs per seed in sub-policy training", min=1)
  rollout: int = option(20, "env steps per rollout", min=1)
  env_steps: int = option(640_000, "sub-policy training env steps per seed", min=1)
  train_horizon: int = option(100, "sub-policy episode limit in training (env steps)", min=1)
  # PPO with 2 epochs x 2 minibatches at lr 1e-3: chosen over objnav's 4 x 4 at 5e-4 for about half the time at
  # a similar success, when the study was set up; A2C at 5e-4 learnt nothing in the default budget
  learning: Learning = option(factory=lambda: Learning(lr=1e-3, epochs=2, minibatches=2))
  network: Network = option(factory=Network)
  pool: int = option(4096, "training houses (layout seeds 0 .. pool − 1; the validation houses: ψ_y's search)", min=1)
  prior: str = option(
    "mle",
    "how ψ_z is learnt: mle (door connectivity of the training houses) or explore "
    "(random walks on their door graphs)",
    choices=PRIORS,
  )
  prior_houses: int = option(200, "training houses the prior is learnt from (BRM: 200)", min=1)
  explore_trials: int = option(25, "explore prior: random walks from every room of a house", min=1)
  explore_moves: int = option(3, "explore prior: door crossings per random walk", min=1)
  psi0: float = option(brm.PSI_0, "ψ_y0: P(a positive observation | not connected), the search's start")
  psi1: float = option(brm.PSI_1, "ψ_y1: P(a negative observation | connected), the search's start")
  psi_search_rounds: int = option(1, "rounds of ψ_y's local search on validation houses (0: keep the start)", min=0)
  validation_episodes: int = option(64, "validation episodes per seed that score each ψ_y candidate", min=1)
  controller: Controller = option(factory=Controller)
  exploration_steps: tuple = option(
    ("30", "50"), "N: env steps a sub-policy runs before BRM observes and plans again, comma-separated"
  )
  horizons: tuple = option(
    ("300", "500", "1000"),
    "H: episode limits scored, comma-separated (one play to the longest gives every shorter one)",
  )
  eval_episodes: int = option(100, "test episodes per door bin (every policy and seed meets the same ones)", min=1)
  door_bins: tuple = option(
    ("1", "2", "3"),
    "lower edges of the door bins test episodes are drawn in: doors from the spawn room to the nearest target room "
    "(the last bin: that many or more), comma-separated",
  )
  roadmap_episodes: int = option(
    2000, "test episodes of the graph level (roadmap go-to controller as the sub-policy; no physics)", min=1
  )
  distance_bins: tuple = option(
    ("0", "4", "8", "12", "16", "24"),
    "edges (metres from the spawn to the target room) of the success-vs-distance bins",
  )

  @property
  def n_values(self) -> list:
    return [int(n) for n in self.exploration_steps]

  @property
  def h_values(self) -> list:
    return sorted(int(h) for h in self.horizons)

  @property
  def door_edges(self) -> list:
    return [int(b) for b in self.door_bins]

  @property
  def door_labels(self) -> list:
    return door_labels(self.door_edges)

  @property
  def bins(self) -> list:
    return [float(b) for b in self.distance_bins]


def door_labels(edges) -> list:
  """'1 door', '2 doors', '≥ 3 doors' (and 'a–b doors' for a wider bin) of door bins' lower edges."""
  inner = [f"{a}" if b == a + 1 else f"{a}–{b - 1}" for a, b in zip(edges, edges[1:])]
  return [f"{d} door{'s' * (d != '1')}" for d in inner] + [f"≥ {edges[-1]} doors"]
