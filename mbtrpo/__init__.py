"""mbtrpo: MB-TRPO, a model-based teacher whose knowledge is transferred into a TRPO learner.

Importing the package registers the gymnasium environments ``mbtrpo/Pothole-v0`` and
``mbtrpo/HalfCheetah-v5`` (without importing torch, so that the command line starts fast);
importing :mod:`mbtrpo.tasks` registers the ``pothole`` and ``halfcheetah`` tasks.
"""

from mbtrpo.environments import register_environments

register_environments()

__version__ = "0.1.0"
