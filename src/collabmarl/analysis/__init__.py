"""Structural entropy of runs, rollouts and trajectory files: what ``collab entropy`` does.

Above :mod:`collabmarl.entropy` (the maths) and :mod:`collabmarl.rollout` (where trajectories
come from): :mod:`.entropy` collects trajectories and writes a timeline with its figure
(:mod:`.figure`); :mod:`.cli` only parses.
"""
