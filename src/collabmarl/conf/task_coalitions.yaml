# Default coalition layout per task, used when coalition.layout=auto (the default).
# The paper never lists its coalitions (docs/paper-notes.md §8): each default has its reason
# beside it. Tasks that are not listed fall back to `fallback`.
vmas/balance:
  layout: contiguous:2
  reason: agents spawn in index order along the line, so the left pair and the right pair must balance the package's torque
vmas/discovery:
  layout: contiguous:3
  reason: every target needs agents_per_target=2 agents, so the 5 agents form two covering pairs and one scout
vmas/passage:
  layout: contiguous:2
  reason: formation slots are shuffled each episode, so labels split the team into a first and a second wave through the single gap
vmas/wheel:
  layout: contiguous:2
  reason: spinning the line takes two teams pushing its two ends in opposite directions
vmas/football:
  layout: "[0,1,1]"
  reason: the blue team (agent_blue) splits into one defender and two attackers against the scripted red team
# PettingZoo (MPE, SISL) and MAgent2. A layout applies to each agent group on its own; a
# mapping gives each group its own. A group of one agent can only be one coalition (single).
pettingzoo/simple_spread:
  layout: roundrobin:3
  reason: each of the 3 landmarks needs an agent of its own, so each agent is its own coalition, which tells the shared policy's copies apart
pettingzoo/simple_reference:
  layout: contiguous:2
  reason: each of the 2 agents is told the other's goal landmark and must pass its own on, so they are two coalitions of one
pettingzoo/simple_tag:
  layout: contiguous:2
  reason: the 3 adversaries corner a runner as a pair and a flanker ([0,0,1]), and the 2 good agents flee apart ([0,1])
pettingzoo/simple_adversary:
  layout: {adversary: single, agent: "contiguous:2"}
  reason: the 2 good agents split over the 2 landmarks so that the lone adversary cannot tell which one is the target
pettingzoo/simple_world_comm:
  layout: {leadadversary: single, adversary: "contiguous:2", agent: "contiguous:2"}
  reason: the lead adversary commands alone, its 3 followers corner a runner as a pair and a flanker, and the 2 good agents forage apart
pettingzoo/simple_crypto:
  layout: single
  reason: eve, alice and bob are groups of one agent each, so each group is one coalition and the label is constant
pettingzoo/simple_push:
  layout: single
  reason: the adversary and the good agent are groups of one agent each, so each group is one coalition and the label is constant
pettingzoo/simple_speaker_listener:
  layout: single
  reason: the speaker and the listener are groups of one agent each, so each group is one coalition and the label is constant
pettingzoo/multiwalker:
  layout: roundrobin:2
  reason: the 3 walkers carry the package in a row, so the two end walkers hold its ends and the middle one its centre ([0,1,0])
pettingzoo/waterworld:
  layout: contiguous:2
  reason: with n_coop=1 each pursuer catches food alone, so the 2 pursuers forage as two coalitions of one
magent/adversarial_pursuit:
  layout: contiguous:5
  reason: agents spawn at random, so consecutive indices make arbitrary squads, 5 of 5 predators (small enough to surround a prey) and 5 herds of 10 prey
fallback:
  layout: contiguous:2
  reason: two coalitions, the smallest structure that a label can express
