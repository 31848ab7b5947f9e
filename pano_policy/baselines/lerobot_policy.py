"""``--agent lerobot``: any LeRobot policy folder driving through pano's harness, loaded as
``lerobot-eval`` loads it (the policy class of its config's type, ``from_pretrained``, and the
pre- and post-processors saved beside the weights).

Each step hands the policy what its input features ask for, in the values lerobot's loader
gave it in training, built the way ``lerobot-eval --env.type=pano`` builds them
(``lerobot_env.lerobot_observation`` and lerobot's ``preprocess_observation``): the RGB camera,
the depth map in the training's ``depth_output_unit``, the pose as ``observation.state`` and
the goal panorama's views; the 4-d action it returns becomes the discrete action by argmax.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import pano_policy.policies  # noqa: F401  (registers pano's policy types: pano_nav, ...)
from pano_dataset.errors import PanoError
from pano_dataset.format.features import ACTION, DEPTH, POSE_NAMES, STATE, TASK
from pano_dataset.hashing import files_sha256
from pano_dataset.sim.actions import Action
from pano_policy.evaluation.agents import Agent, AgentSpec, register_agent
from pano_policy.policies.frames import GOAL_DEPTH, GOAL_RGB, RGB

if TYPE_CHECKING:
    from lerobot.configs import PreTrainedConfig

POLICY_FILES = ("config.json", "model.safetensors", "policy_preprocessor.json",
                "policy_postprocessor.json")
"""What ``save_pretrained`` and lerobot-train write into a ``pretrained_model`` folder."""
TRAIN_CONFIG = "train_config.json"
"""lerobot-train's record of the run beside the weights: it holds the loader's depth unit."""
DEVICE = "cpu"  # the harness steps one frame at a time, in CPU worker processes
GIVEN = {RGB: 3, DEPTH: 1, GOAL_RGB: 3, GOAL_DEPTH: 1}
"""The images pano's env gives a policy, by key, with their channels."""


def policy_config(spec: AgentSpec, world) -> tuple[Path, PreTrainedConfig]:
    """The config of ``spec.policy`` (pano's types registered), refused with one clear line
    unless it is a policy folder that drives pano's 4 actions from what the env gives, at the
    world's resolution."""
    import lerobot.policies  # noqa: F401  (registers lerobot's own policy types)
    from lerobot.configs import FeatureType, PreTrainedConfig

    if spec.policy is None:
        raise PanoError("--agent lerobot needs --policy DIR (a LeRobot pretrained_model folder)")
    folder = Path(spec.policy)
    if not folder.is_dir():
        raise PanoError(f"{folder}: no such policy folder")
    missing = [name for name in POLICY_FILES if not (folder / name).is_file()]
    if missing:
        raise PanoError(f"{folder}: not a LeRobot policy folder (no {', '.join(missing)})")
    try:
        kind = json.loads((folder / POLICY_FILES[0]).read_text()).get("type")
    except (OSError, ValueError, AttributeError) as exc:
        raise PanoError(f"{folder / POLICY_FILES[0]}: not a policy config ({exc})") from exc
    known = PreTrainedConfig.get_known_choices()
    if kind not in known:
        raise PanoError(f"{folder}: a model of type {kind!r}, not a LeRobot policy (known: "
                        f"{', '.join(sorted(known))})")
    try:
        config = PreTrainedConfig.from_pretrained(folder)
    except Exception as exc:  # draccus and the config's own checks raise many kinds
        raise PanoError(f"{folder}: its {kind} config does not load ({exc})") from exc
    action = config.output_features.get(ACTION)
    if action is None or tuple(action.shape) != (len(Action),):
        raise PanoError(f"{folder}: a {kind} model without pano's {len(Action)}-d action output")
    n = world.sim.resolution
    for key, feature in config.input_features.items():
        if feature.type is FeatureType.VISUAL:
            if key not in GIVEN:
                raise PanoError(f"{folder}: the policy reads the camera {key}, which pano's env "
                                f"does not have (it gives {', '.join(GIVEN)})")
            if tuple(feature.shape[-3:]) != (GIVEN[key], n, n):
                raise PanoError(f"{folder}: the policy takes {key} of shape "
                                f"{tuple(feature.shape)}; this env renders {n}² frames")
        elif key != STATE:
            raise PanoError(f"{folder}: the policy reads {key}, which pano's env does not give")
        elif tuple(feature.shape) != (len(POSE_NAMES),):
            raise PanoError(f"{folder}: the policy takes a {key} of shape {tuple(feature.shape)}"
                            f", not pano's pose ({', '.join(POSE_NAMES)})")
    return folder, config


def depth_unit(folder: Path) -> str:
    """The unit lerobot's loader gave the policy depth in: its training's
    ``--dataset.depth_output_unit``, else lerobot's default."""
    from lerobot.configs import DEFAULT_DEPTH_UNIT

    path = folder / TRAIN_CONFIG
    if not path.is_file():
        return DEFAULT_DEPTH_UNIT
    return json.loads(path.read_text()).get("dataset", {}).get("depth_output_unit",
                                                             DEFAULT_DEPTH_UNIT)


def _batch(value):
    """A batch of one: a leading axis on every array of a (nested) observation."""
    if isinstance(value, dict):
        return {k: _batch(v) for k, v in value.items()}
    return value[None]


@register_agent
class LeRobotAgent(Agent):
    name = "lerobot"
    uses_info = "the true pose (info['pose'] as observation.state), for a policy that reads it"

    @classmethod
    def check(cls, spec: AgentSpec, world) -> dict:
        super().check(spec, world)
        folder, config = policy_config(spec, world)
        files = sorted(p for p in folder.rglob("*") if p.is_file())
        return {"policy": {"folder": str(folder), "type": config.type,
                           "sha256": files_sha256(files, folder)[0]}}

    def __init__(self, spec: AgentSpec, world) -> None:
        super().__init__(spec, world)
        from lerobot.configs import PipelineFeatureType
        from lerobot.policies.factory import get_policy_class, make_pre_post_processors

        folder, config = policy_config(spec, world)
        config.device = DEVICE
        self.policy = get_policy_class(config.type).from_pretrained(folder, config=config)
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config, pretrained_path=str(folder),
            preprocessor_overrides={"device_processor": {"device": DEVICE}})
        # what the policy reads: its input features as its pre-processor passes them on (a
        # pano_nav's goal-views step adds the goal panorama, which the env gives)
        features = {PipelineFeatureType.OBSERVATION: dict(config.input_features)}
        self.keys = set(self.preprocessor.transform_features(features)
                        [PipelineFeatureType.OBSERVATION])
        self.depth_unit = depth_unit(folder)

    def reset(self, observation: dict, info: dict) -> None:
        super().reset(observation, info)
        self.policy.reset()

    def act(self, observation: dict, info: dict) -> int:
        import torch
        from lerobot.envs.utils import preprocess_observation

        from pano_policy.evaluation.lerobot_env import lerobot_observation

        raw = lerobot_observation(observation, info["pose"], self.depth_unit)
        batch = {k: v for k, v in preprocess_observation(_batch(raw)).items() if k in self.keys}
        batch["task"] = [TASK]
        with torch.inference_mode():
            action = self.postprocessor(self.policy.select_action(self.preprocessor(batch)))
        return int(action[0].argmax())
