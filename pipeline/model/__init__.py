"""The pure model of ttm-pipe: plain data in, plain data out, no file access.

Only numpy, scipy, scikit-learn and networkx may be imported here (checked by the
import-linter contract in ``pyproject.toml``).
"""

from pipeline.model.actions import HANDS, Hand, Observation, action_id

__all__ = ["HANDS", "Hand", "Observation", "action_id"]
