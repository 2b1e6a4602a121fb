"""spalp: curriculum teachers (Random, ALP-GMM, SPALP) for reinforcement learning.

``import spalp`` only needs numpy, scipy, scikit-learn and threadpoolctl. Environments, the
Stable-Baselines3 glue, plotting and the Ray backend live in sub-packages that import their heavy
dependencies lazily.
"""

from spalp.tasks import TaskSpace

__version__ = "0.1.0"

__all__ = ["TaskSpace", "__version__"]
