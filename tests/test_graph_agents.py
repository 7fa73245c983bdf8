"""The graph-prior agents: prior graphs against co-occurrences counted by hand in a tiny spec's houses, MGRL's
structure update and distance features on hand-worked cases, the GTN's channel softmax and meta-path product
against numpy, where each agent's graph enters, and one agent per graph family trained and scored from the CLI."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from tiny import tiny_spec

from jaxnav import priors
from jaxnav.envs.objnav import ACTIONS, ObjectNav
from jaxnav.layout import SLOTS_PER_ROOM
from jaxnav.nn import actor_critic, graph
from jaxnav.nn.actor_critic import AGENTS, TARGET_INPUTS, make_actor_critic
from jaxnav.spec import default_spec
from jaxnav.splits import layout_keys
from jaxnav.tasks.objnav.config import ObjNavConfig, Scenes
from jaxnav.tasks.objnav.trainer import make_trainer, training_tasks
from jaxnav.train import main as train_main


def counted_by_hand(spec, layouts):
  """Loops over houses, rooms, furniture slots and target slots: (same_room (K, N, N), near (N, N))."""
  n, f = priors.num_nodes(spec), spec.num_furniture
  same, near = np.zeros((spec.num_rooms, n, n)), np.zeros((n, n))
  for h in range(layouts.room_active.shape[0]):
    lay = jax.tree_util.tree_map(lambda x: np.asarray(x[h]), layouts)
    for cell in np.flatnonzero(lay.room_active):
      here = {int(c) for s, c in enumerate(lay.furn_class) if s // SLOTS_PER_ROOM == cell and c >= 0}
      here |= {f + int(c) for c, s in zip(lay.target_class, lay.target_furn) if c >= 0 and s // SLOTS_PER_ROOM == cell}
      for i in here:
        for j in here:
          same[lay.room_type[cell], i, j] += 1
    for c, s in zip(lay.target_class, lay.target_furn):
      if c >= 0 and lay.furn_class[s] >= 0:
        near[lay.furn_class[s], f + c] += 1
  return same, near


def test_prior_counts_match_cooccurrences_counted_by_hand():
  spec = tiny_spec()
  env = ObjectNav(spec)
  layouts = jax.jit(jax.vmap(lambda k: env.sample_params(k).layout))(layout_keys(0, 24))
  counts = priors.count(spec, layouts)
  same, near = counted_by_hand(spec, layouts)
  assert float(counts.houses) == 24 and same.sum() > 0 and near.sum() > 0
  np.testing.assert_array_equal(counts.same_room, same)
  np.testing.assert_array_equal(counts.near, near)


def test_prior_thresholds_on_a_hand_worked_case():
  """Three objects (furniture 0, 1; target 2), two room types, 10 houses; thresholds room 0.5, near 0.2, and
  pairs counted under 0.15 × 10 = 1.5 times are noise."""
  same_room = np.zeros((2, 3, 3))
  same_room[0][np.diag_indices(3)] = [3, 4, 0]
  same_room[1][np.diag_indices(3)] = [2, 2, 5]
  same_room[0, 0, 1] = same_room[0, 1, 0] = 2  # type 0: 2 of the rarer's 3 rooms -> an edge
  same_room[1, 0, 1] = same_room[1, 1, 0] = 1  # type 1: half the rarer's rooms, but 1 < 1.5 -> noise
  same_room[1, 1, 2] = same_room[1, 2, 1] = 2  # type 1: all the rarer's 2 rooms -> an edge
  near = np.zeros((3, 3))
  near[0, 2], near[1, 2] = 1, 4  # the target's 5 placements: 1 beside furniture 0 (noise), 4 beside furniture 1
  graphs = priors.build(priors.Counts(jnp.float32(10), jnp.asarray(same_room), jnp.asarray(near)), 0.5, 0.2, 0.15)
  # over all rooms: 0-1 share 3 of 5 (an edge), 1-2 share 2 of 5 (none); 1-2 are near (an edge)
  np.testing.assert_array_equal(graphs.objects, [[0, 1, 0], [1, 0, 1], [0, 1, 0]])
  np.testing.assert_array_equal(graphs.rooms[0], [[0, 1, 0], [1, 0, 0], [0, 0, 0]])
  np.testing.assert_array_equal(graphs.rooms[1], [[0, 0, 0], [0, 0, 1], [0, 1, 0]])
  np.testing.assert_array_equal(graphs.rooms[2], np.eye(3))  # the identity channel


def test_structure_update_joins_objects_close_at_consecutive_steps():
  adj = jnp.zeros((4, 4)).at[0, 1].set(1.0).at[1, 0].set(1.0)
  close = np.zeros((3, 2, 4), bool)
  close[0, 0, 2], close[1, 0, 3] = True, True  # env 0: object 2 then 3 in one episode -> edge 2-3
  close[1, 1, 0], close[2, 1, 1] = True, True  # env 1: 0 then 1, but an episode begins at step 2 -> no edge
  close[2, 0, 3] = True  # 3 then 3: no self-loop
  start = np.zeros((3, 2), bool)
  start[2, 1] = True
  new, counts = priors.structure_update(adj, jnp.zeros((4, 4)), jnp.asarray(close), jnp.asarray(start))
  expected = np.asarray(adj).copy()
  expected[2, 3] = expected[3, 2] = 1.0
  np.testing.assert_array_equal(new, expected)
  # with a count threshold of 2 the pair waits for a second sighting, which a later rollout brings
  once, counts = priors.structure_update(adj, jnp.zeros((4, 4)), jnp.asarray(close), jnp.asarray(start), 2)
  np.testing.assert_array_equal(once, adj)
  assert counts[2, 3] == counts[3, 2] == 1 and counts.sum() == 2
  twice, counts = priors.structure_update(once, counts, jnp.asarray(close), jnp.asarray(start), 2)
  np.testing.assert_array_equal(twice, expected)
  np.testing.assert_array_equal(counts, 2 * (expected - np.asarray(adj)))  # capped at the threshold
  # two objects close at both steps of one env: one sighting of the pair, not two
  both = jnp.ones((2, 1, 2), bool)
  _, counts = priors.structure_update(jnp.zeros((2, 2)), jnp.zeros((2, 2)), both, jnp.zeros((2, 1), bool), 5)
  np.testing.assert_array_equal(counts, [[0, 1], [1, 0]])


def test_close_objects_reads_the_scan():
  spec = tiny_spec()
  classes = jnp.array([0, 1, 2, 2 + spec.num_furniture, 3])  # nothing, wall, furniture 0, target 0, furniture 1
  depth = jnp.array([1.0, 1.0, 1.0, 1.4, 2.0])
  close = np.asarray(priors.close_objects(spec, classes, depth, 1.5))
  assert set(np.flatnonzero(close)) == {0, spec.num_furniture}  # furniture 1 is too far


def test_training_grows_mgrls_graph():
  """One update in the default houses: MGRL's graph starts as the counted prior and gains the pairs its envs saw
  close at consecutive steps (the other agents' graphs get no gradient: see the test above)."""
  cfg = ObjNavConfig(envs=16, rollout=20, seeds=1, scenes=Scenes(pool=64), priors=priors.Priors(structure_count=1))
  trainer = make_trainer(cfg, default_spec(), "a2c", agent="mgrl")  # the paper's rule: an edge at the first meeting
  tasks = jax.jit(lambda: training_tasks(trainer, cfg))()
  state = jax.jit(trainer.init)(jax.random.key(0), tasks)
  after, _ = jax.jit(lambda s, t: trainer.run(s, 1, t))(state, tasks)
  before, now = np.asarray(state.params["graph"]["adj"]), np.asarray(after.params["graph"]["adj"])
  np.testing.assert_array_equal(before[0], tasks.prior.objects)
  assert (now >= before).all() and now.sum() > before.sum()


def test_node_scores_keep_each_objects_nearest_ray():
  classes = jnp.array([[0, 1, 2, 2, 4], [3, 3, 3, 1, 0]])  # two scans of 5 rays
  depth = jnp.array([[1.0, 2.0, 6.0, 2.0, 8.0], [4.0, 0.0, 7.0, 1.0, 8.0]])
  score = np.asarray(graph.node_scores(classes, depth, 3, 8.0))  # nodes 0, 1, 2 = classes 2, 3, 4
  np.testing.assert_allclose(score, [[0.75, 0.0, 0.0], [0.0, 1.0, 0.0]])  # node 2 seen at the range: 0


def reference_norm(h, add=False):
  """seongjunyun/Graph_Transformer_Networks' `norm`, transcribed: transpose, drop (or set) the diagonal, D^-1 on
  the left with inf -> 0, transpose back."""
  h = h.T * (1 - np.eye(len(h))) + (np.eye(len(h)) if add else 0)
  deg = h.sum(1)
  inv = np.where(deg > 0, 1 / np.where(deg > 0, deg, 1), 0.0)
  return (np.diag(inv) @ h).T


def numpy_gtn(ws, adj):
  """The reference GTN's adjacency path: softmax channel selections, H = Q1 Q2, then H = norm(H) Q_l per later
  layer; and each channel's GCN aggregation norm(H, add=True).t()."""
  select = [np.einsum("ck,knm->cnm", np.exp(w) / np.exp(w).sum(1, keepdims=True), adj) for w in ws]
  h = select[0] @ select[1]
  for q in select[2:]:
    h = np.stack([reference_norm(c) for c in h]) @ q
  return h, np.stack([reference_norm(c, add=True).T for c in h])


def test_gtn_channel_softmax_and_meta_path_match_numpy():
  rng = np.random.default_rng(0)
  adj = (rng.random((5, 6, 6)) < 0.3).astype(np.float32)
  adj[:, :, 2] = 0.0  # no edges into node 2: inf -> 0
  layer = graph.gtn_meta_paths(out_channels=2, layers=2)
  assert all(np.allclose(p["w"], 0.1) for p in layer.init(jax.random.key(0), 5))  # the reference's constant
  params = [{"w": jnp.asarray(rng.normal(size=(2, 5)), jnp.float32)} for _ in range(3)]
  meta, aggregate = numpy_gtn([np.asarray(p["w"]) for p in params], adj)
  out = layer.apply(params, jnp.asarray(adj))
  np.testing.assert_allclose(out, meta, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(graph.gcn_adjacency(out), aggregate, rtol=1e-5, atol=1e-6)
  soft = np.asarray(graph.gt_conv(2).apply(params[0], jnp.asarray(adj)))
  s = np.exp(params[0]["w"]) / np.exp(params[0]["w"]).sum(1, keepdims=True)
  np.testing.assert_allclose(soft[1], sum(s[1, k] * adj[k] for k in range(5)), rtol=1e-5, atol=1e-6)


def test_mgrl_distance_features_on_a_hand_computed_case():
  h = jnp.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])  # cos(0,1) 0, cos(0,2) = cos(1,2) = 1/√2
  d = np.asarray(graph.target_distances(h))
  np.testing.assert_allclose(d, [[0, 1, 1 - 2**-0.5], [1, 0, 1 - 2**-0.5], [1 - 2**-0.5] * 2 + [0]], atol=1e-6)
  visible = jnp.array([[True, True, False], [False, False, False], [False, True, True]])  # left, front, right
  to_target = jnp.asarray(d[2])  # the target is node 2
  # a view that sees nothing reads the largest distance of any node (here 1 − 1/√2)
  np.testing.assert_allclose(graph.view_distances(visible, to_target), [1 - 2**-0.5, 1 - 2**-0.5, 0.0], atol=1e-6)
  z = np.asarray(graph.standardised(jnp.asarray(d)))
  np.testing.assert_allclose(z, (d - d.mean(1, keepdims=True)) / d.std(1, keepdims=True), rtol=1e-5)
  emb = graph.mgrl_gcn(8, 4)
  x = jax.random.normal(jax.random.key(1), (3, 5))
  out = emb.apply(emb.init(jax.random.key(2), 5), x, jnp.asarray([[0, 1, 0], [1, 0, 0], [0, 0, 0.0]]))
  np.testing.assert_allclose(out.sum(-1), 1.0, rtol=1e-5)  # softmax rows: cosines in [0, 1]
  assert (np.asarray(graph.target_distances(out)) <= 1 + 1e-6).all()


def random_obs(spec, shape, key):
  """Random observations of the default spec with batch shape `shape`."""
  num_classes, rays = len(spec.class_names), spec.sensor["rays"]
  ks = jax.random.split(key, 5)
  return {
    "classes": jax.random.randint(ks[0], shape + (rays,), 0, num_classes),
    "views": jax.random.bernoulli(ks[1], 0.5, shape + (3, num_classes)),
    "depth": jax.random.uniform(ks[2], shape + (rays,), maxval=spec.sensor["max_range"]),
    "room": jax.nn.one_hot(jax.random.randint(ks[3], shape, 0, spec.num_rooms), spec.num_rooms) > 0,
    "target": jax.random.randint(ks[4], shape, 0, spec.num_targets),
  }


@pytest.mark.parametrize(
  "agent, core, target",
  [
    ("plain", "lstm", "cosine"),
    ("plain", "ff", "cosine"),
    ("plain", "lstm", "one-hot"),
    ("gcn_input", "lstm", "cosine"),
    ("gtn_critic", "lstm", "one-hot"),
    ("plain", "lstm", "match"),
    ("plain", "lstm", "word"),
    ("mgrl", "lstm", "word"),
    ("gtn_policy", "lstm", "cosine"),
    ("mgrl_graph_only", "lstm", "cosine"),
  ],
)
def test_unroll_is_apply_step_by_step(agent, core, target):
  """The batched unroll (encoder and heads once over all steps, the recurrence scanned) gives what stepping
  `apply` through the sequence gives, the core zeroed where an episode starts."""
  spec, steps, n = default_spec(), 5, 3
  net = make_actor_critic(spec, len(ACTIONS), hidden=16, core=core, agent=agent, target_input=target)
  params = net.init(jax.random.key(1))
  obs = random_obs(spec, (steps, n), jax.random.key(0))
  prev = jax.random.randint(jax.random.key(3), (steps, n), 0, len(ACTIONS) + 1)
  start = jnp.array([[0, 1, 0], [0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0]], bool)
  carry = jax.tree_util.tree_map(lambda c: c + 0.5, net.initial_carry((n,)))  # a core mid-episode
  logits, values = net.unroll(params, carry, obs, prev, start)
  for t in range(steps):
    o = jax.tree_util.tree_map(lambda x: x[t], obs)
    carry, step_logits, step_value = net.apply(params, net.reset(carry, start[t]), o, prev[t])
    np.testing.assert_allclose(logits[t], step_logits, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(values[t], step_value, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize(
  "target, on_cosine, on_words",
  [("cosine", True, True), ("word", False, True), ("one-hot", False, False), ("match", False, False)],
)
def test_target_inputs_read_what_they_say(monkeypatch, target, on_cosine, on_words):
  """The network's output depends on how similar the target's word is to the rays' and views' classes only with the
  cosine input, and on the target's word vector only with the word and cosine inputs (the papers' input reads the
  word, never a cosine): the same parameters and observations give the same logits and values when those are
  redrawn, where they are not read."""
  spec, n = default_spec(), 8
  obs = random_obs(spec, (n,), jax.random.key(0))
  classes, words, cosine = actor_critic.class_tables(spec)

  def outputs(cos, target_words):
    monkeypatch.setattr(actor_critic, "class_tables", lambda *_: (classes, target_words, cos))
    net = make_actor_critic(spec, len(ACTIONS), hidden=16, agent="gcn_input", target_input=target)
    params = net.init(jax.random.key(2))
    return net.apply(params, net.initial_carry((n,)), obs, jnp.zeros(n, jnp.int32))[1:]

  rng = np.random.default_rng(0)
  other_cosine = rng.uniform(-1, 1, cosine.shape).astype(np.float32)
  other_words = rng.normal(size=words.shape).astype(np.float32)
  base = outputs(cosine, words)
  differs = lambda other: not all(np.allclose(a, b) for a, b in zip(base, other))  # noqa: E731
  assert differs(outputs(other_cosine, words)) == on_cosine
  assert differs(outputs(cosine, other_words)) == on_words


def test_mgrl_view_distances_carry_their_contrast_at_initialisation(spec):
  """MGRL's three view distances from the network's first parameters, over random views of the default spec's
  objects under a prior of 160 edges: the raw 1 − cos spreads over less than 0.01 (an 'object in view' bit), the
  standardised features both MGRL arms read spread over at least 0.05; and the two arms read them alike, the
  graph-only arm without the visual inputs alone (MGRL's ablation)."""
  nodes = priors.num_nodes(spec)
  upper = np.triu(np.random.default_rng(0).random((nodes, nodes)) < 160 / (nodes * (nodes - 1) / 2), 1)
  adj = jnp.asarray(upper | upper.T, jnp.float32)
  node_words = jnp.asarray(actor_critic.class_tables(spec)[0][priors.FIRST_OBJECT_CLASS :, 2:])
  visible = jax.random.bernoulli(jax.random.key(3), 0.1, (512, 3, nodes))
  target = jax.random.randint(jax.random.key(4), (512,), 0, spec.num_targets)
  target_node = spec.num_furniture + target
  for agent in ("mgrl", "mgrl_graph_only"):
    params = make_actor_critic(spec, len(ACTIONS), hidden=16, agent=agent).init(jax.random.key(1))
    h = graph.mgrl_gcn(actor_critic.MGRL_HIDDEN, actor_critic.MGRL_DIM).apply(params["graph"]["net"], node_words, adj)
    raw = graph.target_distances(h)[target_node]  # (512, N)
    seen = np.asarray(visible.any(-1))  # views that see an object
    spread = lambda d: float(np.asarray(graph.view_distances(visible, d))[seen].std())  # noqa: E731
    assert spread(raw) < 0.01 and spread(graph.standardised(raw)) >= 0.05, (agent, spread(raw))
  full, alone = (set(actor_critic.input_names(a, "word")["encoder"]) for a in ("mgrl", "mgrl_graph_only"))
  assert alone < full and "mgrl view distances" in alone
  assert full - alone == {"ray class words", "view classes", "room bits", "target word", "target word gating the rays"}


@pytest.mark.parametrize("agent", AGENTS)
def test_every_agent_feeds_its_graph_where_it_says(agent):
  """The graph features reach the policy, the critic or both as AGENTS places them (gradients of the logits and
  the value with respect to the graph network's parameters, on random observations of the default spec)."""
  spec, n = default_spec(), 4
  net = make_actor_critic(spec, len(ACTIONS), hidden=16, agent=agent)
  obs = random_obs(spec, (n,), jax.random.key(0))
  params = net.init(jax.random.key(2))
  family, place = AGENTS[agent]
  if family is None:
    assert "graph" not in params
    return
  adj = params["graph"]["adj"]
  params["graph"]["adj"] = jax.random.bernoulli(jax.random.key(1), 0.3, adj.shape).astype(adj.dtype)

  def reach(output):  # |∂ output / ∂ graph parameters|, the prior adjacency aside (it is not learnt)
    def f(g):
      return net.apply({**params, "graph": g}, net.initial_carry((n,)), obs, jnp.zeros(n, jnp.int32))[output].sum()

    grads = jax.grad(f)(params["graph"])
    assert not np.abs(grads["adj"]).any()  # the prior is counted (and MGRL's grown), never moved by a gradient
    return sum(float(jnp.abs(x).sum()) for k, v in grads.items() if k != "adj" for x in jax.tree_util.tree_leaves(v))

  policy, value = reach(1), reach(2)
  assert (policy > 0) == (place in ("input", "policy", "alone")), (policy, value)
  assert (value > 0) == (place in ("input", "critic", "alone")), (policy, value)


@pytest.mark.parametrize(
  "argv, message",
  [
    (["--agent", "a2c,gcn"], "--agent 'gcn' is unknown"),
    (["--room-threshold", "0"], "--room-threshold and --near-threshold must lie in (0, 1]"),
  ],
)
def test_bad_graph_settings_exit_2(tmp_path, capsys, argv, message):
  out = tmp_path / "never"
  assert train_main(["--task", "objnav"] + argv + ["--out", str(out)]) == 2
  err = capsys.readouterr().err
  assert message in err and err.count("\n") == 1 and not out.exists()


def test_each_target_input_has_the_parameters_it_reads(spec):
  """Only what a target input reads is a parameter (a checkpoint of each mode keeps its shape): the word vector's
  projection for word and cosine, the gate for word, the free target embeddings for match."""
  keys = {t: set(make_actor_critic(spec, len(ACTIONS), target_input=t).init(jax.random.key(0))) for t in TARGET_INPUTS}
  common = {"mix", "policy", "value", "core", "project", "ray_unit", "rays"}
  assert keys == {
    "cosine": common | {"target_project"},
    "word": common | {"target_project", "ray_gate"},
    "one-hot": common,
    "match": common | {"target_match"},
  }
