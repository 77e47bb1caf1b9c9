"""``hsn_sim/Track-v1``: motion tracking as a package, in the shape of dm_control's and mjlab's tracking tasks.

- :mod:`.config`: every setting in one frozen dataclass tree (saved whole with each policy)
- :mod:`.rewards`, :mod:`.observations`, :mod:`.terminations`: pure functions over batched arrays
- :mod:`.motions`: the references as flat arrays, and failure-weighted start sampling over time bins
- :mod:`.batch`: N humanoids stepped together (physics in threads, the rest in numpy)
- :mod:`.env`: the gymnasium environment (the manual is its docstring)
- :mod:`.vec_env`: the same N times over as a stable-baselines3 ``VecEnv``
- :mod:`.references`: standing, the packaged clips, checks of references before training
"""

from hsn_sim.envs.tracking.config import TrackingConfig
from hsn_sim.envs.tracking.env import TrackingEnv
from hsn_sim.envs.tracking.vec_env import BatchedTrackingEnv

__all__ = ["BatchedTrackingEnv", "TrackingConfig", "TrackingEnv"]
