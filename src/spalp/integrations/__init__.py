"""Adapters that run spalp beside the RL tools people already use.

- :mod:`spalp.integrations.syllabus`: :class:`~spalp.integrations.syllabus.SpalpCurriculum`, any
  spalp teacher as a `Syllabus <https://github.com/RyanNavillus/Syllabus>`_ curriculum (its
  multiprocessing sync wrappers included), and
  :class:`~spalp.integrations.syllabus.SpalpTaskWrapper`, the env side for Syllabus's workers.
  Needs the ``syllabus`` extra (``syllabus-rl`` 0.7).

Nothing is imported here: ``import spalp.integrations`` stays light, and each adapter module
imports its library only when it is imported itself. See docs/integrations.md (CARL included).
"""
