"""The expert as an agent: the datasets' planner and discretizer, executed in the harness.

It plans on the map from the true start to the true goal (both from ``info``), so it is the
harness's upper bound, not a map-free method: an episode file holds only starts from which
this plan drives to the goal without a collision, so anything but success points at the
harness."""

from __future__ import annotations

from pano_dataset.errors import PanoError
from pano_dataset.expert.discretizer import DiscretizeError, discretize
from pano_dataset.expert.planner import GoalPlanner
from pano_dataset.sim.actions import Action
from pano_dataset.sim.pose import Pose2D
from pano_policy.evaluation.agents import Agent, register_agent


@register_agent
class ExpertAgent(Agent):
    name = "expert"
    uses_info = "the map, the true start and goal"

    def reset(self, observation: dict, info: dict) -> None:
        super().reset(observation, info)
        start, goal = Pose2D.from_array(info["pose"]), Pose2D.from_array(info["goal"])
        planner = GoalPlanner(self.world.navmap, (goal.x, goal.y), self.world.planner)
        (plan,) = planner.plan([(start.x, start.y)])
        if plan is None:
            raise PanoError(f"episode {info['episode_id']}: the goal cannot be reached")
        try:
            self.actions = list(discretize(start, plan.waypoints, self.world.sim.robot))
        except DiscretizeError:
            self.actions = [Action.STOP]
        self.actions.reverse()

    def act(self, observation: dict, info: dict) -> int:
        return int(self.actions.pop()) if self.actions else int(Action.STOP)
