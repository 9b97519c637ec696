"""Every topic a message crosses the network on, in one place.

Agents, the mission protocol, the hardware seam and the runtimes all publish and subscribe by
these names, so a reader (or a packet capture) can tell what a topic carries without searching
the code. Topics on a robot's local bus (agents of one node talking to each other) start with
``local/`` and never leave the node; they are the agents' own business and stay beside them.

Endpoints are ``"NODE/AGENT"`` (``bnmrta.runtime.base``); the world process is the node
`WORLD_NODE`.
"""

from __future__ import annotations

# --- the MRTA process (bnmrta.agents.mrta, bnmrta.agents.information) ------------------------
#: announcement: the auctioneer's call for proposals
CFP = "mrta/cfp"
#: submission: a robot's (or a team leader's batch of) success rates
BID = "mrta/bid"
#: the allocation, sent to every bidder until acknowledged
AWARD = "mrta/award"
#: "start executing": sent once every bidder acknowledged the award
EXECUTE = "mrta/execute"
#: acknowledgement of an award or an execute request
ACK = "mrta/ack"
#: a robot asks the auctioneer for an MRTA process (it saw a trigger)
NEED = "mrta/need"
#: decentralized set-up: auctioneer <-> team leader relay of CFPs, bids and awards
RELAY = "mrta/relay"
#: a robot about to start a task claims it; a holder under a better award objects
CLAIM = "mrta/claim"

# --- auctioneer selection (bnmrta.agents.mrta) ------------------------------------------------
#: the auctioneer's heartbeat
BEAT = "coord/beat"
#: bully election: "are you alive?"
ELECTION = "coord/election"
#: bully election: "yes, I am"
ALIVE = "coord/alive"
#: a newly elected auctioneer announces itself
ANNOUNCE = "coord/announce"
#: decentralized set-up: a team leader's heartbeat and announcement, to every robot
LEADER = "coord/leader"
#: decentralized set-up: bully election of a team leader, "are you alive?" and "yes, I am"
TEAM_ELECTION = "coord/team_election"
TEAM_ALIVE = "coord/team_alive"

# --- information exchange (bnmrta.agents.information, bnmrta.agents.decision) ---------------
#: a robot's pose, battery, failure flag and held task, to its coordinators
POSE = "info/pose"
#: obstacles a robot sensed, to the team
MAP = "info/map"
#: a task list (statuses), to the team
TASKS = "info/tasks"
#: a member of a multi-robot task arrived at its point
COOP = "coop/arrived"

# --- run-time requests from an operator (bnmrta.mission.requests, bnmrta.agents.information) --
#: an operator's request (add or cancel a task, change a priority, a robot out of or back in
#: service), to every robot, retried to each until it acknowledges
OPS_REQUEST = "ops/request"
#: a robot's acknowledgement of a request: applied, duplicate, deferred or refused
OPS_ACK = "ops/ack"

# --- the mission protocol between robot processes and the world process (bnmrta.mission) ----
#: a robot process reports who it sees, until the mission starts
READY = "mission/ready"
#: the world starts the mission (its epoch); sent again to a robot that (re)joins
START = "mission/start"
#: the world ends the mission
END = "mission/end"
#: a robot's agents' events, to the world's monitor (a batch per message: `{"events": [...]}`)
EVENTS = "mission/events"
#: a robot's attempts and counters, answered to END
REPORT = "mission/report"
#: the world to one robot process: a scripted `crash` fault, the process kills itself (SIGKILL)
CRASH = "mission/crash"

# --- the hardware seam (bnmrta.world.remote) --------------------------------------------------
#: a robot process asks the world to act (drive, stop, detect, move a target, scan)
HW_CMD = "hw/cmd"
#: the world: an action ended
HW_DONE = "hw/done"
#: the world: a robot's state changed
HW_STATE = "hw/state"

# --- consoles of other processes (bnmrta.serve.live, bnmrta.serve.join) ----------------------
#: a console asks the world for the mission so far and to be sent its view from now on
VIEW_SYNC = "console/sync"
#: the world's view, to each console that asked: the history once, then a frame every tenth
#: of a second (new events, every robot's true pose), addressed to that console only
VIEW = "console/view"

# --- presence (bnmrta.runtime) ------------------------------------------------------------------
#: delivered by a runtime, never published: a process appeared or disappeared
#: (content ``{"node": str, "alive": bool}``)
LIVELINESS = "liveliness"

#: the world process's node name
WORLD_NODE = "world"
#: the node an operator's requests come from (endpoints ``operator/<name>``)
OPERATOR_NODE = "operator"

NETWORK_TOPICS: tuple[str, ...] = (
    CFP, BID, AWARD, EXECUTE, ACK, NEED, RELAY, CLAIM, BEAT, ELECTION, ALIVE, ANNOUNCE, LEADER,
    TEAM_ELECTION, TEAM_ALIVE, POSE, MAP, TASKS, COOP, OPS_REQUEST, OPS_ACK, READY, START, END,
    EVENTS, REPORT, CRASH, HW_CMD, HW_DONE, HW_STATE, VIEW_SYNC, VIEW, LIVELINESS)
