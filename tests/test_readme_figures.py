"""The README's figures are the committed files' figures: each entry below formats values read from a file under
eval/ and the text must appear in README.md word for word, so a re-committed result whose README was not updated
fails here. Fields are dotted paths into the JSON file; the format `%` prints a fraction as a percentage with one
decimal, `k` a count in thousands, `,` a count with thousands separators."""

import json
import string
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]

DEFAULT, STUDY, GRAPH = "eval/objnav/default/summary.json", "eval/objnav/study/summary.json", "eval/objnav/graph_agents"
MGRL_ROW, PPO_ROW = "eval/benchmark/objnav-v1/mgrl/mgrl_ppo-test.json", "eval/benchmark/objnav-v1/ppo/ppo-test.json"
SB3_ROW = "eval/benchmark/objnav-v1/sb3_ppo/sb3_ppo-test.json"
FIGURES = [
  (DEFAULT, "unseen houses: success **{mgrl_ppo.unseen_scenes.success:%} ± {mgrl_ppo.unseen_scenes.success_ci:%} %**"),
  (DEFAULT, "SPL {mgrl_ppo.unseen_scenes.spl:%}; random {random.unseen_scenes.success:%} ± 0.0"),
  (STUDY, "PPO **{ppo.unseen_scenes.success:%} ± {ppo.unseen_scenes.success_ci:%} %**"),
  (STUDY, "A2C {a2c.unseen_scenes.success:%} ± {a2c.unseen_scenes.success_ci:%}"),
  (
    f"{GRAPH}/summary.json",
    "MGRL **{mgrl_ppo_sampled.unseen_scenes.success:%} ± {mgrl_ppo_sampled.unseen_scenes.success_ci:%} %**, plain "
    "{ppo_sampled.unseen_scenes.success:%} ± {ppo_sampled.unseen_scenes.success_ci:%}, scene-prior GCN "
    "{gcn_input_ppo_sampled.unseen_scenes.success:%} ± {gcn_input_ppo_sampled.unseen_scenes.success_ci:%}, GTN "
    "critic {gtn_critic_ppo_sampled.unseen_scenes.success:%} ± {gtn_critic_ppo_sampled.unseen_scenes.success_ci:%}",
  ),
  (MGRL_ROW, "MGRL **{metrics.success:%} ± {metrics.success_ci:%} %** (SPL {metrics.spl:%})"),
  (PPO_ROW, "packaged PPO {metrics.success:%} ± {metrics.success_ci:%} (SPL {metrics.spl:%})"),
  (SB3_ROW, "(200k steps) {metrics.success:%} with {metrics.false_stop:%} % false stops"),
  (
    "eval/bench/env.json",
    "{mjx_steps_per_s:k}k physics steps/s against {mujoco_c_steps_per_s:k}k (**ratio {ratio:.1f}**), the lean\n"
    "loop's {mujoco_c_best_steps_per_s:k}k (**ratio_best {ratio_best:.1f}**) and `mujoco.batch`'s "
    "{mujoco_batch_steps_per_s:k}k (**ratio_batch {ratio_batch:.2f}**)",
  ),
  ("eval/bench/env.json", "(physics only, {mujoco_c_rollout_steps_per_s:k}k)"),
  ("eval/bench/collider.json", "{speedup:.2f}× the in-graph env"),
  (
    "eval/bench/keys.json",
    "{jaxnav_episodes_per_s:,} episodes/s vs {torch_loop_episodes_per_s:.0f} one agent after another "
    "({ratio_loop:.1f}×) and {torch_vmap_episodes_per_s:,.0f} with `torch.func` vmap ({ratio_vmap:.2f}×)",
  ),
  (
    "eval/bench/keys_2dev.json",
    "{jaxnav_episodes_per_s:,} vs {torch_loop_episodes_per_s:,.0f} ({ratio_loop:.1f}×) and\n"
    "{torch_vmap_episodes_per_s:,.0f} ({ratio_vmap:.2f}×)",
  ),
  ("eval/bench/maml_sinusoid.json", "(MSE {maml_mse:.2f} vs {pretrained_mse:.2f} pre-trained)"),
  ("eval/bench/maml.json", "the vmapped (N, α, β) grid search ({grid.speedup:.1f}×)"),
  (
    "eval/bench/devices.json",
    "({episodes_per_s.1:,} vs {episodes_per_s.2:,}\nepisodes/s, {ratio:.2f}×)",
  ),
  (
    "eval/bench/objnav.json",
    "the study's LSTM network trains at {jaxnav_lstm_steps_per_s:k.1}k env steps/s against "
    "{env_only_steps_per_s:k.1}k for the env alone ({train_over_env_lstm:.2f}) and {ratio_torch_lstm:.2f}× "
    "PyTorch's LSTM PPO; feed-forward {jaxnav_steps_per_s:k.1}k vs {env_only_steps_per_s:k.1}k "
    "({train_over_env:.2f}), {ratio_torch:.2f}× PyTorch; network for network {ratio_brax_same_net:.2f}× brax",
  ),
  (
    "eval/bench/graph_agents.json",
    "each agent's env steps/s {overhead_gcn_input:.2f}×\n(`gcn_input`) to {overhead_mgrl_graph_only:.2f}× "
    "(`mgrl_graph_only`) plain's",
  ),
  (
    "eval/bench/graph_agents.json",
    "({gtn_jaxnav_samples_per_s:k}k vs {gtn_torch_samples_per_s:k}k\nsamples/s, {ratio_gtn_torch:.2f}×)",
  ),
  (
    "eval/bench/savn.json",
    "{jaxnav_episodes_per_s:.1f} vs {torch_loop_episodes_per_s:.1f} ({ratio_loop:.2f}×) and "
    "{torch_vmap_episodes_per_s:.1f} episodes/s ({ratio_vmap:.2f}×); on a\nfresh network's 4-step episodes, "
    "{fresh_start.ratio_loop:.2f}× and {fresh_start.ratio_vmap:.2f}×",
  ),
  (
    "eval/bench/roomnav.json",
    "{jaxnav_episodes_per_s:,} vs {numpy_episodes_per_s:,} episodes/s\n(**{ratio:.1f}×**) and vs numba's "
    "{numba_episodes_per_s:,} (**{ratio_numba:.2f}×**)",
  ),
]


class Figures(string.Formatter):
  """str.format over a JSON tree: dotted fields walk dicts; `%`, `k`, `k.1` and `,` as the module says."""

  def get_field(self, name, args, kwargs):
    value = kwargs["tree"]
    for part in name.split("."):
      value = value[part]
    return value, name

  def format_field(self, value, spec):
    if spec == "%":
      return f"{100 * value:.1f}"
    if spec.startswith("k"):
      return f"{value / 1000:.{spec[2:] or 0}f}"
    return format(value, spec)


@pytest.mark.parametrize("path, template", FIGURES, ids=[f"{p}:{i}" for i, (p, _) in enumerate(FIGURES)])
def test_the_readme_quotes_the_committed_figure(path, template):
  text = Figures().format(template, tree=json.loads((ROOT / path).read_text()))
  readme = (ROOT / "README.md").read_text()
  assert text in readme, f"README.md does not say {text!r} (from {path})"
