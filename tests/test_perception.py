"""The perception: backbone weights, the heads on its features, the pretraining classifier they read,
and the memo that runs each frame once."""
import copy
import logging
import urllib.error

import pytest
import torch
from tensordict.nn import InteractionType, set_interaction_type

from roep.checkpoint import load_agent
from roep.choices import CLASSIFIER_FUSIONS, NEVER_NAMED, NEVER_SURE
from roep.env.roep_env import STOP
from roep.losses import ROEPLoss
from roep.modules import Agent, Backbone
from roep.modules import perception
from roep.modules.agent import MEMORY_DIM
from roep.modules.perception import FeatureMemo
from roep.objects import NAMES
from roep.rollout import collect_episodes

RES = 32


@pytest.fixture()
def env(small_renderer):
    from roep.env import ROEPEnv

    return ROEPEnv("L3", batch_size=6, resolution=RES, seed=0, renderer=small_renderer)


def test_weights_choices(tmp_path, monkeypatch, caplog):
    def offline(*args, **kwargs):
        raise urllib.error.URLError("offline")

    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", offline)
    with pytest.raises(perception.WeightsUnavailable, match="perception.weights=random or a PATH"):
        Backbone("imagenet")
    with caplog.at_level(logging.WARNING):
        auto = Backbone("auto")
    assert auto.weights_used == "random" and "RANDOM backbone" in caplog.text
    random_a, random_b = Backbone("random"), Backbone("random")
    assert all(torch.equal(a, b) for a, b in zip(random_a.state_dict().values(), random_b.state_dict().values()))
    from torchvision.models import resnet18

    net = resnet18(weights=None)
    path = tmp_path / "bb.pt"
    torch.save({"backbone": {k: v for k, v in net.state_dict().items() if not k.startswith(("layer3", "layer4", "fc"))}}, path)
    loaded = Backbone(str(path))
    assert loaded.weights_used.startswith("file:") and torch.equal(loaded.body[0].weight, net.conv1.weight)


def test_the_paper_s_head_reads_the_features_alone_and_other_heads_are_named():
    plain = Agent("random", input_size=RES)
    assert plain.head.in_keys == ["features"] and plain.visual_dim == 256
    with pytest.raises(ValueError, match="unknown fusion 'sum'; valid: concat, detect_inventory, detect_tally"):
        Agent("random", input_size=RES, fusion="sum")


def test_detector_head_max_pools_each_cell_and_says_where_each_map_peaks(named_weights):
    """Our head: the word's linear detectors applied to every cell, max-pooled, so a pattern in one
    cell counts as much as anywhere (no dilution of small objects); then each map's soft-argmax (x, y)
    in [-1, 1]: a pattern moved across the view keeps what is seen and moves where it is seen."""
    torch.manual_seed(0)
    classifier = torch.load(named_weights, weights_only=True)["classifier"]
    head = perception.DetectorHead(classifier, queried=4, generic=6).eval()
    maps = 4 + 6 + 1
    word, query = torch.randn(2, 10), torch.tensor([3, 11])
    features = torch.zeros(2, 128, 8, 10)
    features[:, :, 1, 8] = 20 * torch.randn(128)  # one strong cell, row 1 of 8, column 8 of 10
    visual = head(features, word, query)
    assert visual.shape == (2, 3 * maps + len(NAMES)) and head.out_dim == visual.shape[1]
    detectors = head.detectors(word).view(2, 4, 129)
    cells = torch.einsum("bkc,bchw->bkhw", detectors[..., :128], features) + detectors[..., 128, None, None]
    assert torch.allclose(visual[:, :4], cells.amax(dim=(-2, -1)), atol=1e-5)
    xs, ys = visual[:, maps:2 * maps], visual[:, 2 * maps:3 * maps]
    assert ((xs >= -1) & (xs <= 1) & (ys >= -1) & (ys <= 1)).all()
    strong = visual[:, :4].abs() > 5  # the maps that respond to the cell point at it
    assert strong.any()
    assert torch.allclose(xs[:, :4][strong], torch.tensor(-1 + 2 * 8 / 9), atol=0.05)
    assert torch.allclose(ys[:, :4][strong], torch.tensor(-1 + 2 * 1 / 7), atol=0.05)
    moved = head(torch.roll(features, shifts=-6, dims=-1), word, query)  # now column 2
    assert torch.allclose(moved[:, :maps], visual[:, :maps], atol=1e-5)
    assert (moved[:, maps:maps + 4][strong] < xs[:, :4][strong] - 1).all()
    other_word = head(features, torch.randn(2, 10), query)
    assert not torch.allclose(other_word[:, :4], visual[:, :4])
    assert torch.allclose(other_word[:, 4:maps], visual[:, 4:maps])  # the generic and named maps ignore the word


def test_named_head_adds_the_pretrained_classifier_s_score_of_the_queried_object(named_weights, env):
    """Our head's last map: the frozen pretraining classifier's log-probability that each cell shows
    the queried object (peak and where). It depends on the query's index, not on the learnt word; it
    is saved with the model and never trained."""
    torch.manual_seed(0)
    agent = Agent(named_weights, input_size=RES, fusion="detect_inventory").eval()
    head = agent.head.module
    assert agent.head.in_keys == ["features", "word", "query"] and head.out_dim == 3 * (16 + 48 + 1) + len(NAMES)
    assert {"named_weight", "named_bias"} <= set(head.state_dict()) and not any("named" in n for n, _ in head.named_parameters())
    saved = torch.load(named_weights, weights_only=True)["classifier"]
    features = torch.randn(2, 128, 5, 7)
    query, word = torch.tensor([3, 11]), torch.randn(2, 10)
    visual = head(features, word, query)
    logp = (torch.einsum("nc,bchw->bnhw", saved["weight"].flatten(1), features)
            + saved["bias"][:, None, None]).log_softmax(1).clamp(min=-perception.NAMED_FLOOR)
    expected = logp[torch.arange(2), query + 1]  # class 0 is "none"
    named = 16 + 48  # the last pooled map
    assert torch.allclose(visual[:, named], expected.flatten(1).amax(-1), atol=1e-5)
    assert torch.allclose(head(features, torch.randn(2, 10), query)[:, named], visual[:, named])
    assert not torch.allclose(head(features, word, query + 1)[:, named], visual[:, named])
    td = env.reset().set("memory", agent.initial_memory(6))
    assert agent.policy()(td)["visual"].shape == (6, head.out_dim)
    with pytest.raises(ValueError, match="fusion=detect_tally needs a backbone file that keeps its pretraining classifier"):
        Agent("random", input_size=RES, fusion="detect_tally")


def test_inventory_head_adds_what_the_classifier_names_anywhere_in_view(named_weights):
    """fusion=detect_inventory: the maps' vector, then for each catalogue object the frozen
    classifier's highest probability in any cell, whatever is asked: it tells one object in view from
    two, which max-pooled maps cannot."""
    torch.manual_seed(0)
    head = Agent(named_weights, input_size=RES, fusion="detect_inventory").eval().head.module
    maps = 3 * (16 + 48 + 1)
    saved = torch.load(named_weights, weights_only=True)["classifier"]
    features = torch.randn(2, 128, 5, 7)
    query, word = torch.tensor([3, 11]), torch.randn(2, 10)
    visual = head(features, word, query)
    probs = (torch.einsum("nc,bchw->bnhw", saved["weight"].flatten(1), features)
             + saved["bias"][:, None, None]).softmax(1)
    assert torch.allclose(visual[:, maps:], probs[:, 1:].flatten(2).amax(-1), atol=1e-5)
    assert torch.equal(head(features, torch.randn(2, 10), query + 1)[:, maps:], visual[:, maps:])
    with pytest.raises(ValueError, match="fusion=detect_inventory needs a backbone file that keeps its pretraining classifier"):
        Agent("random", input_size=RES, fusion="detect_inventory")


def test_count_head_adds_how_many_other_objects_the_inventory_names(named_weights):
    """fusion=detect_tally's head: detect_inventory's vector, then the sum of its entries but the
    queried object's: two other objects named means the queried one is not on the table."""
    torch.manual_seed(0)
    inventory = Agent(named_weights, input_size=RES, fusion="detect_inventory").eval().head.module
    torch.manual_seed(0)
    head = Agent(named_weights, input_size=RES, fusion="detect_tally").eval().head.module
    assert head.out_dim == inventory.out_dim + 1
    features = torch.randn(2, 128, 5, 7)
    query, word = torch.tensor([3, 11]), torch.randn(2, 10)
    visual = head(features, word, query)
    named = visual[:, -1 - len(NAMES):-1]
    assert torch.allclose(visual[:, :-1], inventory(features, word, query), atol=1e-6)
    others = named.sum(-1) - named[torch.arange(2), query]
    assert torch.allclose(visual[:, -1], others, atol=1e-6) and not torch.allclose(visual[:, -1], named.sum(-1))
    assert not torch.allclose(head(features, word, query + 1)[:, -1], visual[:, -1])


def test_tally_reaches_the_predictor_alone_as_the_highest_count_so_far(named_weights, env):
    """fusion=detect_tally: the count's vector, whose last number skips the memory cell; the memory
    ends with its highest value so far, which the predictor reads and the move policy and the
    baseline do not."""
    torch.manual_seed(0)
    agent = Agent(named_weights, input_size=RES, fusion="detect_tally", move_input="memory_visual").eval()
    torch.manual_seed(0)
    inventory = Agent(named_weights, input_size=RES, fusion="detect_inventory").eval()
    features, word, query = torch.randn(2, 128, 5, 7), torch.randn(2, 10), torch.tensor([3, 11])
    assert torch.equal(agent.visual(features, word, query)[:, :-1], inventory.visual(features, word, query))
    cell = agent.memory.module
    visual, memory = torch.randn(2, agent.visual_dim), torch.randn(2, MEMORY_DIM + 1)
    out = cell(visual, word, memory)
    assert out.shape == (2, MEMORY_DIM + 1)
    assert torch.equal(out[:, -1], torch.maximum(memory[:, -1], visual[:, -1]))
    other = visual.clone()
    other[:, -1] += 5.0  # the count alone changes: only the tally entry does
    assert torch.equal(cell(other, word, memory)[:, :-1], out[:, :-1]) and not torch.equal(cell(other, word, memory), out)
    episodes = collect_episodes(env, agent.policy(), agent.initial_memory(6), keep=("move_log_prob",))
    steps, loss_fn = episodes["steps"], ROEPLoss(agent)
    states = loss_fn.states(steps)
    mask = steps["mask"]
    log_probs = torch.log_softmax(loss_fn.move_logits(states).masked_fill(~steps["action_mask"], float("-inf")), -1)
    acted = log_probs.gather(-1, steps["move"].unsqueeze(-1)).squeeze(-1)
    assert torch.allclose(acted[mask], steps["move_log_prob"][mask], atol=1e-5)
    tallied = states["memory"][..., -1]
    assert torch.all(tallied[:, 1:][mask[:, 1:]] >= tallied[:, :-1][mask[:, 1:]])  # never falls
    moved = states.clone()
    moved["memory"][..., -1] += 5.0
    moved["visual"][..., -1] += 5.0
    assert torch.equal(loss_fn.move_logits(moved), loss_fn.move_logits(states))
    assert torch.equal(loss_fn.values(moved), loss_fn.values(states))
    predictor = agent.predictor[0].module
    assert not torch.allclose(predictor(moved["memory"]), predictor(states["memory"]))


def test_the_count_gate_stops_where_two_others_are_named_and_the_predictor_answers_no(named_weights, env):
    """acting.stop_when_named=N (detect_tally): acting greedily, a step stops where the memory's count
    of other objects named exceeds N and the predictor answers no; a count at N, or a yes, is left to
    the other rules; sampled moves never; an agent whose policy plays it stops where the gate says."""
    from roep.modules.agent import NO, StopWhenSure

    gate = StopWhenSure(NEVER_SURE, named=1.9)
    moves = torch.tensor([[2.0, 1.0, 0.0]]).expand(3, 3)
    answers = torch.tensor([[0.6, 0.0], [0.0, 0.6], [0.6, 0.0]])  # no, yes, no: never sure (p 0.65)
    assert answers.argmax(-1).tolist() == [NO, 1 - NO, NO]
    memory = torch.zeros(3, MEMORY_DIM + 1)
    memory[:, -1] = torch.tensor([2.05, 2.05, 1.9])
    made = torch.zeros(3, dtype=torch.int64)
    with set_interaction_type(InteractionType.DETERMINISTIC):
        gated = gate(moves, answers, made, memory)
    assert gated.argmax(-1).tolist() == [STOP, 0, 0]
    with set_interaction_type(InteractionType.RANDOM):
        assert torch.equal(gate(moves, answers, made, memory), moves)
    td = env.reset()
    played = {}
    for named in (NEVER_NAMED, 0.0):
        torch.manual_seed(0)
        agent = Agent(named_weights, input_size=RES, fusion="detect_tally", greedy_moves="move_or_stop",
                      stop_when_named=named).eval()
        with torch.no_grad():
            agent.actor[0].module.net[-1].bias.copy_(torch.tensor([3.0, 3.0, -3.0]))  # a policy that keeps moving
            agent.predictor[0].module.bias.copy_(torch.tensor([5.0, -5.0]) * (1 if NO == 0 else -1))  # it answers no
        with set_interaction_type(InteractionType.DETERMINISTIC):
            played[named] = agent.policy()(td.clone().set("memory", agent.initial_memory(6)))
    assert len(agent.actor.module) == 3  # the gate sits between the action head and the distribution
    counted = played[0.0]["memory"][:, -1] > 0
    assert counted.any() and (played[NEVER_NAMED]["move"] != STOP).all()
    assert torch.equal(played[0.0]["move"] == STOP, counted)
    with pytest.raises(ValueError, match="stop_when_named=1.9 reads detect_tally's count; fusion='detect_inventory' has none"):
        Agent(named_weights, input_size=RES, fusion="detect_inventory", stop_when_named=1.9)
    with pytest.raises(ValueError, match=r"stop_when_named=-1.0 is not valid; it must be in \[0, 20\] \(20: never\)"):
        Agent(named_weights, input_size=RES, fusion="detect_tally", stop_when_named=-1.0)
    with pytest.raises(ValueError, match=r"stop_when_sure_from=-1 is not valid; it must be >= 0"):
        Agent("random", input_size=RES, stop_when_sure_from=-1)


@pytest.mark.parametrize("fusion", CLASSIFIER_FUSIONS)
def test_a_named_head_s_checkpoint_loads_with_its_own_classifier(fusion, named_weights, smoke_run, tmp_path):
    """load_agent builds a model whose head reads the classifier from its checkpoint alone (the
    classifier is saved in it), as evaluation does, and computes the same visual vectors."""
    state = torch.load(smoke_run / "L2" / "final.pt", weights_only=True)
    p = state["config"]["perception"]
    torch.manual_seed(0)
    agent = Agent(named_weights, input_size=p["input_size"], fusion=fusion, move_input=p["move_input"]).eval()
    p["fusion"], state["model"] = fusion, agent.state_dict()
    if fusion != "detect_tally":  # the count stop reads the tally's count, which this head has not
        state["config"]["acting"]["stop_when_named"] = NEVER_NAMED
    path = tmp_path / "named.pt"
    torch.save(state, path)
    loaded, _ = load_agent(path)
    features, word, query = torch.randn(3, 128, 4, 4), torch.randn(3, 10), torch.tensor([0, 5, 9])
    assert torch.equal(loaded.eval().visual(features, word, query), agent.visual(features, word, query))


def test_channels_last_backbone_computes_the_default_format_features():
    backbone = Backbone("random", 64)
    reference = copy.deepcopy(backbone).to(memory_format=torch.contiguous_format)
    pixels = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    with torch.inference_mode():
        expected = reference.body((pixels / 255.0 - reference.mean) / reference.std)
        features = backbone(pixels)
    assert features.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(features, expected, atol=1e-4, rtol=1e-4)


def test_feature_memo_runs_each_frame_once_per_distinct_backbone():
    first, twin, other = Backbone("random", 32), Backbone("random", 32), Backbone("random", 32)
    with torch.no_grad():
        other.body[0].weight.mul_(2.0)  # other weights: other features
    memo = FeatureMemo()
    for backbone in (first, twin, other):
        memo.attach(backbone)
    pixels = torch.randint(0, 256, (3, 3, 32, 32), dtype=torch.uint8)
    with torch.inference_mode():
        features = first(pixels)
        again = twin(pixels[[2, 0]])
        others = other(pixels)
        assert (memo.computed, memo.reused) == (6, 2)
        assert torch.equal(again, features[[2, 0]]) and not torch.allclose(others, features)
        memo.clear()
        first(pixels)
    assert memo.computed == 9
