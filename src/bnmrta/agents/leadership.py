"""Team leaders of a decentralized set-up, and their re-election when one falls silent.

The thesis's decentralized set-up (Figs. 7.4-7.5) has a leader per team, who relays the MRTA
process to its members, and chooses the auctioneer among the leaders. The mission file names the
first leaders; a leader whose computer dies is replaced the way the distributed set-up replaces
its auctioneer: the current leader sends a heartbeat to the whole team every
`coordinator_period` (every robot hears it, so every robot knows the current leaders); a member
that has not heard it for `coordinator_timeout` starts a bully election on the robot order
within its team (it asks the better-ranked members; if none answers within `election_timeout`,
it takes over with the next term and says so). The new leader asks for an MRTA process, and
from then on is a candidate for auctioneer (`candidates`).

What a robot knows of the leaders is in its KB (`leaders`, `leader_terms`), so a backup agent or
a restarted process carries on from it.
"""

from __future__ import annotations

from bnmrta.agents.framework import AgencyKind, Agent
from bnmrta.runtime.base import Message, Performative
from bnmrta.topics import CFP, LEADER, TEAM_ALIVE, TEAM_ELECTION


def current_leaders(agent: Agent) -> dict[str, str]:
    """Team -> its leader, as this robot knows it now (the mission's leaders at first)."""
    known = agent.kb.get_meta("leaders")
    return dict(known) if known else dict(agent.settings.system.leaders)


def current_leader(agent: Agent, robot_id: str) -> str | None:
    """The leader of `robot_id`'s team as this robot knows it (None outside teams)."""
    team = agent.settings.team_of(robot_id)
    return current_leaders(agent).get(team) if team is not None else None


def candidates(agent: Agent) -> tuple[str, ...]:
    """Robots that may run the auction now, best first: the current leaders when
    decentralized, else the set-up's fixed candidates."""
    if agent.settings.system.kind != "decentralized":
        return agent.settings.candidates()
    return tuple(sorted(set(current_leaders(agent).values()), key=agent.settings.rank))


class TeamElectionAgent(Agent):
    """Knows its team's leader; elects a new one when it falls silent (decentralized only)."""

    name = "team_election"
    agency = AgencyKind.DECISION
    thesis_names = ("(team leader election: added, docs/agents.md)",)
    crucial = True

    def setup(self) -> None:
        self.team = self.settings.team_of(self.robot_id)
        self.terms: dict[str, int] = dict(self.kb.get_meta("leader_terms") or {})
        if self.kb.get_meta("leaders") is None:
            self.kb.set_meta("leaders", dict(self.settings.system.leaders))
        self.last_beat = self.now()
        self.electing = False
        self.got_alive = False
        self.on(LEADER, self._leader, [Performative.INFORM])
        self.on(TEAM_ELECTION, self._election, [Performative.REQUEST])
        self.on(TEAM_ALIVE, self._alive, [Performative.AGREE])
        self.on(CFP, self._relayed, [Performative.CFP])
        self.every(self.settings.coordinator_period, self._tick, first=0.0)

    # ------------------------------------------------------------------ who leads
    @property
    def leader(self) -> str | None:
        return current_leaders(self).get(self.team) if self.team is not None else None

    def members(self) -> tuple[str, ...]:
        return self.settings.system.teams.get(self.team, ()) if self.team is not None else ()

    def _set(self, team: str, who: str, term: int) -> None:
        leaders = current_leaders(self)
        was = leaders.get(team)
        if was == who and self.terms.get(team, 0) == term:
            return
        leaders[team] = who
        self.terms[team] = term
        with self.kb.transaction():
            self.kb.set_meta("leaders", leaders)
            self.kb.set_meta("leader_terms", self.terms)
        if was == self.robot_id and who != self.robot_id:
            self.emit("leader_stepped_down", team=team, to=who)

    def _tick(self) -> None:
        if self.team is None:
            return
        if self.leader == self.robot_id:
            self.send(Performative.INFORM, LEADER, {"team": self.team, "leader": self.robot_id,
                                                    "term": self.terms.get(self.team, 0)})
        elif self.now() - self.last_beat > self.settings.coordinator_timeout:
            self.start_election()

    def _leader(self, msg: Message) -> None:
        c = msg.content
        team, who, term = str(c["team"]), str(c["leader"]), int(c["term"])
        if who == self.robot_id:
            return
        rank = self.settings.rank
        if team == self.team and rank(self.robot_id) < rank(who):
            self.start_election()            # bully: a better member is alive
            return
        known, cur = self.terms.get(team, 0), current_leaders(self).get(team)
        if term > known or who == cur or (term == known and cur is not None
                                           and rank(who) <= rank(cur)):
            self._set(team, who, max(term, known))
            if team == self.team:
                self.last_beat = self.now()
                self.electing = False

    def _relayed(self, msg: Message) -> None:
        """A CFP relayed by the team's leader shows it alive, as its heartbeat does."""
        if msg.content.get("relayed_by") == self.leader and self.leader is not None:
            self.last_beat = self.now()

    # ------------------------------------------------------------------ the election
    def _election(self, msg: Message) -> None:
        c = msg.content
        frm = str(c["from"])
        if c.get("team") == self.team and self.settings.rank(self.robot_id) < \
                self.settings.rank(frm):
            self.send(Performative.AGREE, TEAM_ALIVE, {"team": self.team,
                                                       "from": self.robot_id}, frm)
            self.start_election()

    def _alive(self, msg: Message) -> None:
        if msg.content.get("team") == self.team:
            self.got_alive = True

    def start_election(self) -> None:
        """Bully election within the team: ask the better-ranked members, else take over."""
        if self.electing or self.team is None:
            return
        self.electing = True
        self.got_alive = False
        rank = self.settings.rank
        self.emit("leader_election_started", team=self.team, leader_was=self.leader)
        for m in self.members():
            if rank(m) < rank(self.robot_id):
                self.send(Performative.REQUEST, TEAM_ELECTION,
                          {"team": self.team, "from": self.robot_id}, m)
        self.after(self.settings.election_timeout, self._result)

    def _result(self) -> None:
        if not self.electing:
            return
        self.electing = False
        self.last_beat = self.now()
        if self.got_alive or self.team is None:
            return                           # a better member is alive: it will take over
        term = self.terms.get(self.team, 0) + 1
        self._set(self.team, self.robot_id, term)
        self.emit("leader_elected", team=self.team, term=term)
        self.send(Performative.INFORM, LEADER, {"team": self.team, "leader": self.robot_id,
                                                "term": term})
        self.local("mrta/trigger", {"reason": "team leader elected", "originated": True},
                   to="selection")

