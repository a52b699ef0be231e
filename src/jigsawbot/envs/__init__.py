"""Gymnasium environments on the simulated cell (needs the `gym` extra).

Importing this package registers `jigsawbot/SeamInsertion-v0` (`SeamInsertionEnv`)."""

from __future__ import annotations

import gymnasium

from jigsawbot.envs.seam import SeamInsertionEnv

__all__ = ["SeamInsertionEnv"]

ENV_ID = "jigsawbot/SeamInsertion-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="jigsawbot.envs.seam:SeamInsertionEnv")
