"""The trained RL baselines as agents of ``pano-policy eval`` (``--agent ppo``, ``--agent
actor-critic``, ``--agent dfp``): the run folder
``<models>/pano/<env>-<method>/`` (``pano-policy baseline train --out <models>``) driving
through the same harness, episode files and measures as the navigator.

They read the true pose and goal and say ``done`` within 0.5 m of the goal, as the paper set
these methods up; what their network sees is their method's wrapper's (PPO and DFP: the
relative goal vector; the actor-critic: the goal image only); a recurrent state starts afresh
each episode.
"""

from __future__ import annotations

import json

from pano_dataset.errors import PanoError
from pano_dataset.hashing import file_sha256
from pano_dataset.sim.actions import Action
from pano_policy.baselines.rl.observation import at_goal
from pano_policy.baselines.rl.train import MODEL, read_run, run_folder
from pano_policy.evaluation.agents import Agent, AgentSpec, register_agent


class RLAgent(Agent):
    """A trained run of the method ``name`` (``methods.METHODS``)."""

    uses_info = "the true pose and goal (the goal vector; done within 0.5 m of the goal)"

    @classmethod
    def folder(cls, spec: AgentSpec, world):
        """The run folder: ``--policy DIR`` if given, else under the models root."""
        return spec.policy or run_folder(spec.models, world.env, cls.name)

    @classmethod
    def check(cls, spec: AgentSpec, world) -> dict:
        super().check(spec, world)
        folder = cls.folder(spec, world)
        if not (folder / MODEL).is_file():
            raise PanoError(f"{folder}: no trained {cls.name} model ({MODEL}); train it with "
                            f"pano-policy baseline train --method {cls.name} --env {world.env}")
        run = read_run(folder)
        key = run.get("key", {})
        trained = (key.get("scene_sha256"), key.get("resolution"), key.get("robot"))
        here = (world.scene.sha256, world.sim.resolution,
                json.loads(json.dumps(world.sim.robot.to_dict())))
        if trained != here:
            raise PanoError(f"{folder}: trained on another scene, resolution or robot "
                            f"({key.get('env')}, {key.get('resolution')}²) than {world.env}'s "
                            f"{world.sim.resolution}² episodes")
        return {cls.name: {"folder": str(folder), "sha256": file_sha256(folder / MODEL),
                           "frames": run.get("budget", {}).get("done")}}

    def __init__(self, spec: AgentSpec, world) -> None:
        super().__init__(spec, world)
        from pano_policy.baselines.rl.driver import RecurrentDriver
        from pano_policy.baselines.rl.methods import method

        algo = method(self.name)
        self.driver = RecurrentDriver(algo.load(self.folder(spec, world) / MODEL))
        self.observe = algo.wrapper().observe
        self.depth_max = world.sim.robot.depth_max

    def reset(self, observation: dict, info: dict) -> None:
        super().reset(observation, info)
        self.driver.reset()

    def act(self, observation: dict, info: dict) -> int:
        if at_goal(info):
            return int(Action.STOP)
        return self.driver.act(self.observe(observation, info, self.depth_max))


@register_agent
class PPOAgent(RLAgent):
    name = "ppo"


@register_agent
class ActorCriticAgent(RLAgent):
    name = "actor-critic"
    uses_info = ("the true pose and goal (done within 0.5 m of the goal); the network sees the "
                 "goal image, not the goal vector")


@register_agent
class DFPAgent(RLAgent):
    name = "dfp"
