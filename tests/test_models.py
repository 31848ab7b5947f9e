"""The three networks: shapes of every config (the paper's ablations included), a training
step that lowers the loss, a save/load round trip through LeRobot's factories in a fresh
process, and one frame giving one embedding whichever way it arrives."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from helpers import frames_table

from pano_dataset.format.features import ACTION, DEPTH, REWARD, RGB, STATE, decode_depth
from pano_policy.policies import (
    VARIANTS,
    PanoAutoencoderConfig,
    PanoGoalCheckerConfig,
    PanoNavConfig,
)
from pano_policy.policies.encoder import Encoder, EncoderConfig
from pano_policy.policies.frames import GOAL_DEPTH, GOAL_RGB, rgbd

R = 32
ENC = EncoderConfig(resolution=R, num_layers=5)


def _frames(*lead, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(*lead, 3, R, R, generator=g), torch.rand(*lead, 1, R, R, generator=g))


def _nav_batch(config, b=6):
    rgb, depth = _frames(b, config.history)
    grgb, gdepth = _frames(b, 8, seed=1)
    labels = torch.tensor([0, 1, 2, 3, 0, 1][:b])
    return {RGB: rgb, DEPTH: depth, GOAL_RGB: grgb, GOAL_DEPTH: gdepth,
            ACTION: torch.nn.functional.one_hot(labels, 4).float()}


def _checker_batch(b=6):
    rgb, depth = _frames(b)
    grgb, gdepth = _frames(b, 8, seed=1)
    return {RGB: rgb, DEPTH: depth, GOAL_RGB: grgb, GOAL_DEPTH: gdepth,
            REWARD: torch.tensor([[1.0], [0.0]] * (b // 2))}


def _nav(config):
    from pano_policy.policies.pano_nav.modeling_pano_nav import PanoNavPolicy

    return PanoNavPolicy(config)


@pytest.mark.parametrize(("resolution", "layers", "dim"), [(32, 5, 64), (64, 6, 256),
                                                           (256, 6, 4096)])
def test_the_latent_keeps_the_papers_compression(resolution, layers, dim):
    from pano_policy.policies.pano_autoencoder.modeling_pano_autoencoder import (
        PanoAutoencoderPolicy,
    )

    enc = EncoderConfig(resolution=resolution, num_layers=layers)
    assert enc.embedding_dim == dim == resolution**2 * 4 // 64
    model = PanoAutoencoderPolicy(PanoAutoencoderConfig(encoder=enc, device="cpu")).eval()
    batch = {RGB: torch.rand(2, 3, resolution, resolution),
             DEPTH: torch.rand(2, 1, resolution, resolution)}
    assert model.encode(batch).shape == (2, dim)
    x = model.inputs(batch)
    assert model.reconstruct(x).shape == x.shape == (2, 4, resolution, resolution)
    assert len(model.encoder.layers) == len(model.decoder.layers) == layers


LAYER_CASES = {  # layer (in, out, kernel, stride, padding), input shape, product taken
    "conv2d to 1x1": ("Conv2d", (512, 256, 4, 2, 1), (5, 512, 2, 2), True),
    "conv2d to 1x1, bias": ("Conv2d", (8, 6, 3, 1, 1), (5, 8, 1, 1), True),
    "conv2d to 2x2": ("Conv2d", (16, 32, 4, 2, 1), (5, 16, 4, 4), False),
    "conv2d unbatched": ("Conv2d", (16, 32, 4, 2, 1), (16, 2, 2), True),
    "transposed from 1x1": ("ConvTranspose2d", (256, 512, 4, 2, 1), (5, 256, 1, 1), True),
    "transposed from 2x2": ("ConvTranspose2d", (32, 16, 4, 2, 1), (5, 32, 2, 2), False),
}


@pytest.mark.parametrize("case", list(LAYER_CASES))
def test_the_fast_convolutions_compute_what_torchs_compute(case, monkeypatch):
    """Same parameters, same outputs and gradients as the torch layer they stand for; the
    product where the shapes allow it (torch's own code is not called), torch's elsewhere."""
    from pano_policy.policies import layers

    name, (cin, cout, k, s, p), shape, product = LAYER_CASES[case]
    torch.manual_seed(0)
    ours = getattr(layers, name)(cin, cout, k, stride=s, padding=p, bias=case != "conv2d to 1x1")
    theirs = getattr(torch.nn, name)(cin, cout, k, stride=s, padding=p, bias=ours.bias is not None)
    theirs.load_state_dict(ours.state_dict())
    x = torch.randn(*shape, requires_grad=True)
    y_theirs = theirs(x)
    calls = []
    parent = getattr(torch.nn, name).forward
    monkeypatch.setattr(getattr(torch.nn, name), "forward",
                        lambda self, *a: calls.append(1) or parent(self, *a))
    y_ours = ours(x)
    assert bool(calls) != product
    assert y_ours.shape == y_theirs.shape
    torch.testing.assert_close(y_ours, y_theirs, rtol=1e-5, atol=1e-5)
    g = torch.randn_like(y_ours)
    grads = [torch.autograd.grad(y, [x, *m.parameters()], g)
             for y, m in ((y_ours, ours), (y_theirs, theirs))]
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("bad", [dict(resolution=32, num_layers=6), dict(compression=3),
                                 dict(depth_unit="cm"), dict(kernel_size=3)])
def test_shapes_the_layers_cannot_take_are_refused(bad):
    with pytest.raises(ValueError, match="encoder"):
        EncoderConfig(**bad)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_ablation_trains_and_acts(variant):
    config = PanoNavConfig.for_variant(variant, encoder=ENC, device="cpu")
    model = _nav(config)
    batch = _nav_batch(config)
    loss, info = model(batch)
    assert loss.ndim == 0 and 0 <= info["accuracy"] <= 1
    assert model.logits(model.embeddings(batch)).shape == (6, 4 if config.predict_done else 3)
    model.reset()
    rgb, depth = _frames(2)
    grgb, gdepth = _frames(2, 8)
    for _ in range(3):
        action = model.select_action({RGB: rgb, DEPTH: depth, GOAL_RGB: grgb, GOAL_DEPTH: gdepth})
        assert action.shape == (2, 4) and torch.all(action.sum(1) == 1)
        assert config.predict_done or not action[:, 3].any()
    assert len(model._history) == -config.offsets[0] + 1


def test_the_variants_are_the_papers():
    assert set(VARIANTS) == {"5h8g", "1h1g", "5h1g", "5h8g2s", "5h8g-conv", "15h8g-conv",
                             "25h8g-conv", "15h8g-lstm", "5h8g-done"}
    c = PanoNavConfig.for_variant("1h1g", encoder=ENC, device="cpu")
    assert (c.history, c.goal_views, c.offsets) == (1, 1, [0])
    c = PanoNavConfig.for_variant("5h8g2s", encoder=ENC, device="cpu")
    assert c.offsets == [-12, -9, -6, -3, 0]
    with pytest.raises(ValueError, match="unknown pano_nav variant"):
        PanoNavConfig.for_variant("7h8g")


def test_history_repeats_the_first_frame_and_then_slides():
    config = PanoNavConfig.for_variant("5h8g", encoder=ENC, device="cpu")
    model = _nav(config).eval()
    grgb, gdepth = _frames(1, 8)
    seen = []
    original = model.logits
    model.logits = lambda emb: (seen.append(emb.clone()), original(emb))[1]
    frames = [_frames(1, seed=s) for s in range(3)]
    for rgb, depth in frames:
        model.select_action({RGB: rgb, DEPTH: depth, GOAL_RGB: grgb, GOAL_DEPTH: gdepth})
    first = model.encoder.embed(*frames[0])
    assert torch.allclose(seen[0][0, :5], first.expand(5, -1))  # all five = the first frame
    assert torch.allclose(seen[2][0, 2], first[0])  # t-2 at step 2 is the first frame
    assert torch.allclose(seen[2][0, 4], model.encoder.embed(*frames[2])[0])
    model.reset()
    assert not model._history and model._goal is None


@pytest.mark.parametrize("which", ["autoencoder", "nav", "goal_checker"])
def test_a_few_steps_lower_the_loss(which):
    torch.manual_seed(0)
    if which == "autoencoder":
        from pano_policy.policies.pano_autoencoder.modeling_pano_autoencoder import (
            PanoAutoencoderPolicy,
        )

        model = PanoAutoencoderPolicy(PanoAutoencoderConfig(encoder=ENC, device="cpu"))
        rgb, depth = _frames(8)
        batch = {RGB: rgb, DEPTH: depth}
    elif which == "nav":
        config = PanoNavConfig(encoder=ENC, device="cpu")
        model, batch = _nav(config), _nav_batch(config)
    else:
        from pano_policy.policies.pano_goal_checker.modeling_pano_goal_checker import (
            PanoGoalCheckerRewardModel,
        )

        model = PanoGoalCheckerRewardModel(PanoGoalCheckerConfig(encoder=ENC, device="cpu"))
        batch = _checker_batch()
    model.train()
    opt = torch.optim.Adam(model.get_optim_params(), lr=1e-3)
    first = model(batch)[0].item()
    for _ in range(30):
        loss, _ = model(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert model(batch)[0].item() < 0.8 * first


def test_the_goal_checker_reward_is_a_probability():
    from pano_policy.policies.pano_goal_checker.modeling_pano_goal_checker import (
        PanoGoalCheckerRewardModel,
    )

    model = PanoGoalCheckerRewardModel(PanoGoalCheckerConfig(encoder=ENC, device="cpu")).eval()
    p = model.compute_reward(_checker_batch())
    assert p.shape == (6,) and torch.all((p >= 0) & (p <= 1))
    assert PanoGoalCheckerConfig(encoder=EncoderConfig(resolution=256)).encoder.embedding_dim \
        // 4 == 1024  # the paper's goal branch width at D = 4096


RELOAD = """
import json, sys, torch
from safetensors.torch import load_file
import pano_policy  # registers the models with LeRobot's factories
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.rewards.factory import get_reward_model_class
folder, kind, inputs, out = sys.argv[1:]
cfg = json.load(open(folder + "/config.json"))
batch = load_file(inputs)
if kind == "pano_goal_checker":
    model = get_reward_model_class(kind).from_pretrained(folder)
    result = model.compute_reward(batch)
else:
    model = get_policy_class(kind).from_pretrained(folder)
    pre, post = make_pre_post_processors(model.config, pretrained_path=folder)
    result = model.encode(batch) if kind == "pano_autoencoder" else model.select_action(batch)
torch.save(result, out)
"""


def test_save_and_load_in_a_fresh_process_gives_identical_outputs(tmp_path):
    from lerobot.policies.factory import make_pre_post_processors
    from safetensors.torch import save_file

    from pano_policy.policies.pano_autoencoder.modeling_pano_autoencoder import (
        PanoAutoencoderPolicy,
    )
    from pano_policy.policies.pano_goal_checker.modeling_pano_goal_checker import (
        PanoGoalCheckerRewardModel,
    )

    torch.manual_seed(3)
    ae = PanoAutoencoderPolicy(PanoAutoencoderConfig(encoder=ENC, device="cpu")).eval()
    nav = _nav(PanoNavConfig.for_variant("15h8g-lstm", encoder=ENC, device="cpu")).eval()
    gc = PanoGoalCheckerRewardModel(PanoGoalCheckerConfig(encoder=ENC, device="cpu")).eval()
    rgb, depth = _frames(2)
    grgb, gdepth = _frames(2, 8, seed=5)
    batch = {RGB: rgb, DEPTH: depth, GOAL_RGB: grgb, GOAL_DEPTH: gdepth}
    save_file(batch, str(tmp_path / "batch.safetensors"))
    expected = {"pano_autoencoder": ae.encode(batch), "pano_nav": nav.select_action(batch),
                "pano_goal_checker": gc.compute_reward(batch)}
    for model in (ae, nav, gc):
        folder = tmp_path / model.name
        model.save_pretrained(folder)
        if model is not gc:
            for p in make_pre_post_processors(model.config):
                p.save_pretrained(folder)
        assert not list(folder.glob("*.pt")) and not list(folder.glob("*.pkl"))
        out = tmp_path / f"{model.name}.out"
        subprocess.run([sys.executable, "-c", RELOAD, str(folder), model.name,
                        str(tmp_path / "batch.safetensors"), str(out)], check=True)
        got = torch.load(out)
        assert torch.equal(got, expected[model.name]), model.name
        assert json.loads((folder / "config.json").read_text())["type"] == model.name


def test_one_frame_one_embedding_whichever_way_it_arrives(tiny_build, house2):
    """The dataset files (PNG: uint8 RGB, uint16 mm), lerobot's loader (float CHW RGB, depth
    in metres or in mm) and the simulator's layout (H×W×3 uint8, H×W uint16 mm) agree."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tiny_build["autoencoder"]
    t = frames_table(root, [RGB, DEPTH, STATE])
    import cv2

    rgb = cv2.imdecode(np.frombuffer(t[RGB][3].as_py()["bytes"], np.uint8), cv2.IMREAD_COLOR)
    rgb = np.ascontiguousarray(rgb[..., ::-1])
    depth_mm = decode_depth(t[DEPTH][3].as_py()["bytes"])
    assert rgb.dtype == np.uint8 and depth_mm.dtype == np.uint16 and depth_mm.shape == (R, R)
    torch.manual_seed(0)
    enc = Encoder(ENC).eval()
    with torch.no_grad():
        from_files = enc.embed(rgb[None], depth_mm[None])
        for unit in ("m", "mm"):
            item = LeRobotDataset("pano/house2-autoencoder", root=root, depth_output_unit=unit)[3]
            assert item[DEPTH].dtype == torch.float32 and item[RGB].shape == (3, R, R)
            enc.config.depth_unit = unit
            assert torch.equal(enc.embed(item[RGB][None], item[DEPTH][None]), from_files), unit
        from pano_dataset.sim.pose import Pose2D
        from pano_dataset.sim.simulator import Simulator

        with Simulator(house2, resolution=R, renderer="tiny") as sim:
            frame = sim.render(Pose2D(*(float(v) for v in t[STATE][3].as_py())))
        assert frame.rgb.shape == (R, R, 3) and frame.depth.dtype == np.uint16
        assert torch.equal(enc.embed(frame.rgb[None], frame.depth[None]), from_files)
    metres = torch.from_numpy(depth_mm.astype(np.float32) / 1000.0)[None]
    assert torch.equal(rgbd(rgb, depth_mm),
                       rgbd(torch.from_numpy(rgb).permute(2, 0, 1) / 255.0, metres, "m"))
