"""PNG figures of run directories, read only through :mod:`spalp.records` (``spalp plot``).

Every figure function takes run directories or :class:`spalp.records.RunRecord` objects and a
``.png`` path, and returns the path written; the figures of one teacher (:func:`plot_mixtures`,
:func:`plot_alpha`, :func:`plot_task_density`) also take a live teacher or its saved state file
(read by :func:`spalp.records.read_teacher` from the teacher's own fit records and history). A
figure that cannot be drawn from what it was given raises ``ValueError`` saying why. Nothing here
reads a file by name, rebuilds a teacher or recomputes an ALP: the runs' fit logs (``fits.csv``,
``mixtures.npz``) and the teachers' records hold what the teachers fitted.

- :mod:`spalp.plots.curves`: :func:`plot_curves` (% mastered over episodes) and
  :func:`plot_eval_curve` (RL test-set evaluations over env steps), mean +- SE over seeds;
- :mod:`spalp.plots.fits`: :func:`plot_alpha` (SPALP's alpha over episodes, squashing-off
  periods shaded);
- :mod:`spalp.plots.alp_scale`: :func:`plot_alp_scale` (the fits' mean ALP over episodes, log
  scale, against the covariance floor) and :func:`plot_beyond` (the figures of a
  ``spalp reproduce beyond`` directory);
- :mod:`spalp.plots.mixtures`: :func:`plot_mixtures` (the fit windows and Gaussians over the task
  space, in task units);
- :mod:`spalp.plots.density`: :func:`plot_task_density` (where the teacher sampled and the mean
  ALP there, in task units);
- :mod:`spalp.plots.tasks`: :func:`plot_test_tasks` (the walker's test tasks and their returns;
  the tasks' coordinates, which the run records lack, are passed in as :class:`MasteryTasks`);
- :mod:`spalp.plots.dirs`: :func:`plot_dir`, every figure of a run, sweep or folder of runs;
- :mod:`spalp.plots.cli`: :func:`add_plot_parser`, the ``spalp plot`` sub-command.

matplotlib (the ``plot`` extra) is imported inside the drawing functions, on the Agg backend:
importing this package does not import it. The squashing-function figures, the same for every
run, are drawn by ``scripts/plot_squash.py``.
"""

from spalp.plots.alp_scale import plot_alp_scale, plot_beyond
from spalp.plots.cli import add_plot_parser
from spalp.plots.curves import mean_se, plot_curves, plot_eval_curve
from spalp.plots.density import plot_task_density
from spalp.plots.dirs import plot_dir
from spalp.plots.fits import plot_alpha
from spalp.plots.mixtures import PAPER_MIXTURE_EPISODES, plot_mixtures
from spalp.plots.tasks import MasteryTasks, plot_test_tasks

__all__ = [
    "PAPER_MIXTURE_EPISODES",
    "MasteryTasks",
    "add_plot_parser",
    "mean_se",
    "plot_alp_scale",
    "plot_alpha",
    "plot_beyond",
    "plot_curves",
    "plot_dir",
    "plot_eval_curve",
    "plot_mixtures",
    "plot_task_density",
    "plot_test_tasks",
]
