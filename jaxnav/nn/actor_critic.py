"""The navigation actor-critic (SAVN's shape): a ray-scan encoder with the target's word vector, an LSTM (or
feed-forward) core, policy and value heads; the graph-prior agents add a graph network over the object prior
(`AGENTS`). Batch dimensions are free: obs leaves are (..., per-env shape)."""

import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav import priors, semantics
from jaxnav.config import option
from jaxnav.nn import graph
from jaxnav.nn.layers import dense, lstm, lstm_input, lstm_recur
from jaxnav.spec import SceneSpec

CORES = ("lstm", "ff")
# How the target enters: "word", its projected word vector beside the rays' class word vectors and nothing else
# (distil-adapt's and MGRL's input: the target's GloVe vector, no per-ray or per-view comparison with it); the
# word also gates every ray's features channel by channel (Chaplot et al. 2018's gated attention, the
# target-conditioned encoder of target-driven navigation), so which classes matter for a target is learnt;
# "cosine", the word vector and each ray's and view's word-vector cosine with it (a semantic shortcut the papers'
# networks lack); "one-hot", a one-hot target with no word and no cosine (no semantics at all: a held-out target's
# row is never trained); "match", a one-hot target and, where the cosine was, a learned match: a free embedding per
# target dotted with each class's projection, so which classes go with a target is learnt from reward, not given.
TARGET_INPUTS = ("word", "cosine", "one-hot", "match")
RAY_FEATURES = 8  # per ray, from its class, depth and target cosine by one layer shared by every ray
# with the gate a target picks channels, so the classes that go with each target need channels of their own
GATED_RAY_FEATURES = 16
# agent -> (graph network, where its features go): the input of the encoder (so policy and value), the critic
# only (distil-adapt's V = W1·G + W2·f) or the policy only; "plain" has no graph.
AGENTS = {
  "plain": (None, None),
  "gcn_input": ("gcn", "input"),
  "gtn_critic": ("gtn", "critic"),
  "gtn_input": ("gtn", "input"),
  "gtn_policy": ("gtn", "policy"),
  "mgrl": ("mgrl", "input"),
  "mgrl_graph_only": ("mgrl", "alone"),
}
# Graph widths. The papers' 512- and 1024-wide node features are made narrow: per sample, every node carries its
# own hidden units, and those (not the matmuls) are what a CPU pays for (16 wide: a graph agent trained at 0.68x
# a2c's env steps/s; these widths: eval/bench/graph_agents.json).
GCN_WIDTHS = (8, 4)  # scene-prior GCN: hidden node widths, then 1 per node (savn's models/gcn.py: 1024, 1024, 1)
GTN_CHANNELS, GTN_LAYERS, GTN_WIDTH = 2, 1, 4  # the GTN's 2 channels; a two-edge meta-path (distil-adapt)
MGRL_HIDDEN, MGRL_DIM = 32, 16
# Old names still accepted in recipes, flags and checkpoints: the plain network was called "a2c" (its algorithm).
AGENT_ALIASES = {"a2c": "plain"}


def canonical_agent(name: str) -> str:
  """The agent's current name (AGENT_ALIASES maps the old ones)."""
  return AGENT_ALIASES.get(name, name)


@dataclasses.dataclass(frozen=True)
class Network:
  """The actor-critic's shape."""

  core: str = option("lstm", "actor-critic core", choices=CORES)
  hidden: int = option(64, "width of the encoder, the core and the heads", min=1)
  class_dim: int = option(16, "learned projection of the word vectors", min=1)
  target: str = option(
    "cosine",
    "how the target enters: word (its word vector, no cosine with it: distil-adapt's and MGRL's input), cosine "
    "(its word vector and each ray's and view's cosine with it), one-hot (no word, no cosine) or match (one-hot, "
    "and a learned target-class match where the cosine was)",
    choices=TARGET_INPUTS,
  )


class ActorCritic(NamedTuple):
  """init(key) -> params; apply(params, carry, obs, prev_action) -> (carry, logits (..., A), value (...));
  unroll(params, carry, obs (T, b, ...), prev_action (T, b), start (T, b)) -> (logits (T, b, A), values (T, b)),
  apply over a stretch of steps with the core zeroed where an episode starts;
  initial_carry(batch_shape) -> zeros; reset(carry, done (...)) -> carry zeroed where an episode begins;
  with_prior(params, priors.Graphs) -> params holding the agent's prior graph (a leaf no gradient reaches);
  learn_structure(params, obs (T, B, ...), start (T, B)) -> params after MGRL's structure update (others: as is)."""

  init: Callable
  apply: Callable
  unroll: Callable
  initial_carry: Callable
  reset: Callable
  with_prior: Callable
  learn_structure: Callable


def input_names(agent: str, target_input: str) -> dict:
  """{part: sorted inputs}: what the encoder and each head of `agent` read under `target_input` (a run's record
  that its arms differ only in what a claim is about)."""
  family, place = AGENTS[canonical_agent(agent)]
  g = {"gcn": "gcn node outputs", "gtn": "gtn node outputs", "mgrl": "mgrl view distances", None: None}[family]
  heads = {"policy": [g] if place == "policy" else [], "critic": [g] if place == "critic" else []}
  if place == "alone":  # graph-only MGRL: MGRL's ablation removes the visual features, nothing else
    return {"encoder": sorted(["ray depths", g, "previous action"]), **heads}
  target = {
    "word": ["target word", "target word gating the rays"],
    "cosine": ["target word", "target cosines"],
    "one-hot": ["target one-hot"],
    "match": ["target one-hot", "learned target matches"],
  }[target_input]
  visual = ["ray depths", "ray class words", "view classes", "room bits", "previous action"]
  return {"encoder": sorted(visual + target + ([g] if place == "input" else [])), **heads}


def class_tables(spec: SceneSpec, targets=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """(class features (C, 2 + D), target word vectors (T, D), cosine of each class's word with each target's
  (C, T)). Class ids as the scan reports them: 0 nothing, 1 wall, then furniture, then target objects; nothing
  and wall are one-hot bits without a word. `targets`: the names a task's target indexes (default the spec's
  target objects; RoomNav: its room types)."""
  furniture, objects = semantics.class_vectors(spec)
  words = np.concatenate([np.zeros((2, objects.shape[1])), furniture, objects]).astype(np.float32)
  targets = objects if targets is None else semantics.vectors(targets)
  bits = np.zeros((len(words), 2), np.float32)
  bits[0, 0] = bits[1, 1] = 1.0
  unit = lambda v: v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)  # noqa: E731
  return np.concatenate([bits, words], 1), targets.astype(np.float32), (unit(words) @ unit(targets).T)


def make_actor_critic(
  spec: SceneSpec,
  num_actions: int,
  hidden: int = 64,
  core: str = "lstm",
  class_dim: int = 16,
  agent: str = "plain",
  targets=None,
  target_input: str = "cosine",
  structure_count: int = 1,
) -> ActorCritic:
  """Inputs: per ray its depth, a learned projection of its class's word vector and that word's cosine with
  the target's (what lets held-out targets be tried at all); MGRL's left/front/right class bits and the best
  target cosine in each view; BRM's room bits; the target's projected word vector; the previous action (one-hot,
  with an extra 'none' at an episode's start). A graph agent adds its graph features (`AGENTS`):

  - gcn: Yang et al.'s scene prior: a GCN over the object graph, node features the node's observation score (how
    near a ray sees it) and its projected word vector, one output per node, a dense layer of those;
  - gtn: distil-adapt: the GTN's meta-path adjacencies over the room-type channels, a GCN on each with the same
    node features, one output per node and channel, a dense layer of those;
  - mgrl: MGRL: node embeddings by its 2-layer GCN over word vectors, the distances 1 − cos to the target of the
    nearest object seen in each of the left, front and right views (as z-scores over the nodes:
    graph.standardised); its structure update adds a pair seen close at consecutive steps once seen
    `structure_count` times (1: the paper's rule). "alone" (graph-only MGRL: no
    visual features) feeds the core those three distances, the rays' depths (the geometry AI2-THOR's grid gives
    any agent for free: a move into a wall fails there) and the previous action.

  `target_input` (TARGET_INPUTS): "word" drops every target cosine (the papers' input) and gates each ray's
  GATED_RAY_FEATURES channels by sigmoid(W · the target's projected word); "one-hot" drops the cosines too
  and gives the target as a one-hot vector; "match" gives it one-hot and puts a learned target–class score where
  each cosine was.
  """
  if core not in CORES:
    raise ValueError(f"core {core!r} is unknown (choose from {', '.join(CORES)})")
  if target_input not in TARGET_INPUTS:
    raise ValueError(f"target input {target_input!r} is unknown (choose from {', '.join(TARGET_INPUTS)})")
  cosine_in = target_input == "cosine"
  word_in = target_input in ("word", "cosine")  # the target's projected word vector is an input
  gated = target_input == "word"  # ... and gates every ray's features
  scored = target_input in ("cosine", "match")  # a per-ray and per-view target score: the cosine or a learned match
  agent = canonical_agent(agent)
  if agent not in AGENTS:
    raise ValueError(f"agent {agent!r} is unknown (choose from {', '.join(AGENTS)})")
  family, place = AGENTS[agent]
  classes, target_words, cosine = map(jnp.asarray, class_tables(spec, targets))
  rays, max_range = spec.sensor["rays"], spec.sensor["max_range"]
  num_classes, nodes = classes.shape[0], priors.num_nodes(spec)
  target_node = spec.num_furniture + jnp.arange(spec.num_targets)  # (T,) node of each target
  node_words = classes[priors.FIRST_OBJECT_CLASS :, 2:]  # (N, D) word vectors
  project, target_project = dense(class_dim, bias=False), dense(class_dim, bias=False)
  ray_width = GATED_RAY_FEATURES if gated else RAY_FEATURES
  ray_unit, ray_layer, depth_layer, mix = dense(ray_width), dense(hidden), dense(hidden), dense(hidden)
  ray_gate = dense(ray_width)
  cell = lstm(hidden)
  policy_head, value_head = dense(num_actions), dense(1)
  graph_out = {"gcn": hidden, "gtn": hidden, "mgrl": 3, None: 0}[family]
  num_targets = target_words.shape[0]
  if place == "alone":
    mix_in = hidden + graph_out + num_actions + 1
  else:
    mix_in = (
      hidden
      + 3 * num_classes
      + (3 if scored else 0)
      + spec.num_rooms
      + (class_dim if word_in else num_targets)
      + num_actions
      + 1
      + (graph_out if place == "input" else 0)
    )
  head_in = lambda where: hidden + (graph_out if place == where else 0)  # noqa: E731
  graph_net = {
    "gcn": graph.scene_prior_gcn(GCN_WIDTHS),
    "gtn": graph.gtn(GTN_CHANNELS, GTN_LAYERS, GTN_WIDTH),
    "mgrl": graph.mgrl_gcn(MGRL_HIDDEN, MGRL_DIM),
    None: None,
  }[family]
  readout = dense(graph_out)
  prior_shape = {"gcn": (nodes, nodes), "mgrl": (nodes, nodes), "gtn": (spec.num_rooms + 1, nodes, nodes)}

  def init_graph(key):
    k_net, k_out = jax.random.split(key)
    p = {"adj": jnp.zeros(prior_shape[family])}
    if family == "mgrl":
      p["counts"] = jnp.zeros(prior_shape[family])  # pairs seen close at consecutive steps, up to structure_count
    if family == "gcn":
      p["net"], p["readout"] = graph_net.init(k_net, class_dim), readout.init(k_out, nodes)
    elif family == "gtn":
      p["net"] = graph_net.init(k_net, spec.num_rooms + 1, class_dim)
      p["readout"] = readout.init(k_out, GTN_CHANNELS * nodes)
    else:
      p["net"] = graph_net.init(k_net, node_words.shape[1])
    return p

  def init(key):
    ks = jax.random.split(key, 9)
    params = {
      "mix": mix.init(ks[3], mix_in),
      "policy": policy_head.init(ks[5], head_in("policy")),
      "value": value_head.init(ks[6], head_in("critic")),
    }
    if place == "alone":  # graph-only MGRL sees no classes: depths only
      params["depth"] = depth_layer.init(ks[2], rays)
    else:
      params.update(
        {
          "project": project.init(ks[0], classes.shape[1]),
          "ray_unit": ray_unit.init(ks[7], class_dim + 1 + scored),
          "rays": ray_layer.init(ks[2], rays * ray_width),
        }
      )
      if word_in:
        params["target_project"] = target_project.init(ks[1], target_words.shape[1])
      if gated:
        params["ray_gate"] = ray_gate.init(jax.random.fold_in(ks[1], 1), class_dim)
      if target_input == "match":  # (T, class_dim), drawn like a layer's weights: no word vector, no prior
        params["target_match"] = jax.random.normal(ks[1], (num_targets, class_dim)) / jnp.sqrt(class_dim)
    params["policy"]["w"] = params["policy"]["w"] * 0.01  # a near-uniform first policy (PPO practice)
    if core == "lstm":
      params["core"] = cell.init(ks[4], hidden)
    if family is not None:
      params["graph"] = init_graph(ks[8])
    return params

  def graph_features(p, obs, words):
    """(..., graph_out) for a batch of observations; words: (N, class_dim) projected word vectors."""
    adj = jax.lax.stop_gradient(p["adj"])  # the prior is counted (and MGRL's grown), not learnt by gradient
    if family == "mgrl":
      distance = graph.target_distances(graph_net.apply(p["net"], node_words, adj))[target_node]  # (T, N)
      distance = graph.standardised(distance)  # the same scale in both MGRL arms
      return graph.view_distances(obs["views"][..., priors.FIRST_OBJECT_CLASS :], distance[obs["target"]])
    score = graph.node_scores(obs["classes"], obs["depth"], nodes, max_range)  # (..., N)
    return jax.nn.relu(readout.apply(p["readout"], graph_net.apply(p["net"], adj, score, words)))

  def encode(params, obs, prev_action):
    """What the core reads, relu(mix(...)) (..., hidden), and the graph features the heads may add (or None)."""
    previous = jax.nn.one_hot(prev_action, num_actions + 1)
    if place == "alone":
      g = graph_features(params["graph"], obs, None)
      depth = jax.nn.relu(depth_layer.apply(params["depth"], obs["depth"] / max_range))
      return jax.nn.relu(mix.apply(params["mix"], jnp.concatenate([depth, g, previous], -1))), g
    # projections of the class tables once per call, not per env: (C, e) and (T, e)
    embedded = project.apply(params["project"], classes)
    g = None if family is None else graph_features(params["graph"], obs, embedded[priors.FIRST_OBJECT_CLASS :])
    target = obs["target"]  # (...)
    cls = obs["classes"].astype(jnp.int32)  # (..., R)
    # the ray unit on [embedded[cls], depth, cosine] is (embedded W_e)[cls] + depth w_d + cosine w_c + b: the
    # class part is a (C, ray_width) table computed once per call and looked up per ray (exact algebra)
    w, bias = params["ray_unit"]["w"], params["ray_unit"]["b"]
    ray = (embedded @ w[:class_dim])[cls] + (obs["depth"] / max_range)[..., None] * w[class_dim]
    views = obs["views"].astype(jnp.float32)  # (..., 3, C)
    if scored:
      match = cosine.T if cosine_in else jnp.tanh(params["target_match"] @ embedded.T)  # (T, C), in [−1, 1]
      sim = match[target]  # (..., C)
      ray = ray + jnp.take_along_axis(sim, cls, -1)[..., None] * w[class_dim + 1]
      view_sim = [jnp.max(views * sim[..., None, :] - (1 - views), -1)]  # (..., 3): −1 where a view sees nothing
    else:
      view_sim = []
    if word_in:
      target_in = target_project.apply(params["target_project"], target_words)[target]  # (..., class_dim)
    else:
      target_in = jax.nn.one_hot(target, num_targets)
    ray = jax.nn.relu(ray + bias)  # (..., R, ray_width)
    if gated:  # one gate per env, the same for every ray
      ray = ray * jax.nn.sigmoid(ray_gate.apply(params["ray_gate"], target_in))[..., None, :]
    ray = jax.nn.relu(ray_layer.apply(params["rays"], ray.reshape(ray.shape[:-2] + (-1,))))
    room = obs["room"].astype(jnp.float32)
    x = jnp.concatenate(
      [ray, views.reshape(views.shape[:-2] + (-1,)), *view_sim, room, target_in, previous]
      + ([g] if place == "input" else []),
      -1,
    )  # the order of the checkpoints made before one-hot targets
    return jax.nn.relu(mix.apply(params["mix"], x)), g

  def heads(params, x, g):
    """(logits (..., A), value (...)) from the core's output x (..., hidden) and the graph features g."""
    head = lambda where: jnp.concatenate([x, g], -1) if place == where else x  # noqa: E731
    logits = policy_head.apply(params["policy"], head("policy"))
    return logits, value_head.apply(params["value"], head("critic"))[..., 0]

  def apply(params, carry, obs, prev_action):
    x, g = encode(params, obs, prev_action)
    if core == "lstm":
      carry = cell.apply(params["core"], carry, x)
      x = carry[0]
    return (carry, *heads(params, x, g))

  def unroll(params, carry, obs, prev_action, start, states=False):
    """apply over a (T, b) stretch of steps from recurrent state `carry`, the core zeroed where `start`: (logits
    (T, b, A), values (T, b)), with `states` also the core's outputs (T, b, hidden) and its last carry. The
    encoder, the LSTM's input gates and the heads run once over all T·b steps; only the recurrence h W_h is scanned
    (a per-step scan of the whole network pays each layer's fixed cost T times). b may be absent (one episode)."""
    x, g = encode(params, obs, prev_action)  # (T, b, hidden)
    if core == "lstm":

      def step(c, inputs):
        gates_in, begin = inputs
        c = lstm_recur(params["core"], reset(c, begin), gates_in)
        return c, c[0]

      carry, x = jax.lax.scan(step, carry, (lstm_input(params["core"], x), start))
    logits, values = heads(params, x, g)
    return (logits, values, x, carry) if states else (logits, values)

  def initial_carry(shape):
    return (jnp.zeros(shape + (hidden,)),) * 2 if core == "lstm" else ()

  def reset(carry, done):
    return jax.tree_util.tree_map(lambda c: jnp.where(done[..., None], 0.0, c), carry)

  def with_prior(params, graphs: priors.Graphs):
    if family is None:
      return params
    adj = graphs.rooms if family == "gtn" else graphs.objects
    return {**params, "graph": {**params["graph"], "adj": jnp.asarray(adj, jnp.float32)}}

  def learn_structure(params, obs, start):
    if family != "mgrl":
      return params
    close = priors.close_objects(spec, obs["classes"], obs["depth"], spec.sensor["visible_distance"])
    p = params["graph"]
    adj, counts = priors.structure_update(p["adj"], p["counts"], close, start, structure_count)
    return {**params, "graph": {**p, "adj": adj, "counts": counts}}

  return ActorCritic(init, apply, unroll, initial_carry, reset, with_prior, learn_structure)


def from_config(
  n: Network, spec: SceneSpec, num_actions: int, agent: str = "plain", targets=None, structure_count: int = 1
) -> ActorCritic:
  """The actor-critic of shape `n` for `agent` (AGENTS); MGRL's structure update at `structure_count`."""
  return make_actor_critic(spec, num_actions, n.hidden, n.core, n.class_dim, agent, targets, n.target, structure_count)
