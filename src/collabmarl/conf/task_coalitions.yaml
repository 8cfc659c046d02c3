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
fallback:
  layout: contiguous:2
  reason: two coalitions, the smallest structure that a label can express
