"""Which agents each robot runs, per set-up (Figs. 7.2-7.8), and its knowledge base at the start.

Every robot gets the execution agents for the devices it has, the information agents, and the
planning and assistant agents. The robots that may run the auction (the controller; every robot
when distributed) also get the task-allocation agent; in a decentralized set-up every team
member gets it, with the relay of its team and the team's leader election, since any member
may become its team's leader (`bnmrta.agents.leadership`) and a leader the auctioneer. Every
robot runs an auctioneer-selection agent: on the others it only knows (and tracks) who the
auctioneer is, so their triggers reach it.
"""

from __future__ import annotations

from bnmrta.agents.claims import ClaimAgent
from bnmrta.agents.decision import (
    CoordinationAgent,
    DrivingCPTAgent,
    PlanningAgent,
    ReallocationAgent,
    SuccessRateAgent,
)
from bnmrta.agents.execution import ArmAgent, CameraAgent, ConditionAgent, DriveAgent, SensorAgent
from bnmrta.agents.framework import Agent, RobotContext, RobotNode
from bnmrta.agents.information import (
    ExchangeAgent,
    MapFusionAgent,
    MapUpdateAgent,
    RequestAgent,
    TargetDetectionAgent,
    TaskListAgent,
)
from bnmrta.agents.leadership import TeamElectionAgent
from bnmrta.agents.mrta import AuctioneerAgent, SelectionAgent, TeamLeaderAgent
from bnmrta.agents.settings import Settings
from bnmrta.core.domain import Mission, Robot
from bnmrta.kb import KnowledgeBase


def agent_classes(robot: Robot, settings: Settings) -> list[type[Agent]]:
    """The agents of one robot, execution first (the order they start in)."""
    out: list[type[Agent]] = [DriveAgent, ConditionAgent]
    if "camera" in robot.skills:
        out.append(CameraAgent)
    if "arm" in robot.skills:
        out.append(ArmAgent)
    if "sensor" in robot.skills:
        out.append(SensorAgent)
    out += [ExchangeAgent, TaskListAgent, RequestAgent, MapUpdateAgent, MapFusionAgent]
    if "camera" in robot.skills:
        out.append(TargetDetectionAgent)
    out += [PlanningAgent, ClaimAgent, CoordinationAgent, SuccessRateAgent, DrivingCPTAgent,
            ReallocationAgent, SelectionAgent]
    if settings.system.kind == "decentralized" and settings.team_of(robot.id) is not None:
        # any member may become its team's leader, and a leader the auctioneer
        out += [AuctioneerAgent, TeamLeaderAgent, TeamElectionAgent]
    elif robot.id in settings.candidates():
        out.append(AuctioneerAgent)
    return out


def seed_kb(kb: KnowledgeBase, mission: Mission, robot_id: str) -> None:
    """What a robot knows before the mission: robot list, task list, the known map."""
    kb.set_meta("mission", mission.name)
    kb.set_meta("cpts", mission.cpts)
    kb.set_meta("system", mission.system.model_dump(mode="json"))
    kb.seed(mission.robots, mission.tasks)
    if mission.map is not None:
        known = [b for b in mission.map.obstacles if b.known and b.appears_at == 0.0]
        kb.add_obstacles(known, "map", 0.0)


def build_node(ctx: RobotContext) -> RobotNode:
    node = RobotNode(ctx)
    robot = ctx.settings.mission.robot(ctx.robot_id)
    for cls in agent_classes(robot, ctx.settings):
        node.add(cls)
    return node
