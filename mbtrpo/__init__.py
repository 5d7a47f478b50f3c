"""mbtrpo: MB-TRPO, a model-based teacher whose knowledge is transferred into a TRPO learner.

Importing the package registers the gymnasium environment ``mbtrpo/Pothole-v0`` and the
``pothole`` task.
"""

from mbtrpo import tasks as tasks  # registers environments and tasks

__version__ = "0.1.0"
