"""Learning the trajectory library offline with Augmented Random Search (paper II-C, IV-A).

* :mod:`~quadteleop.gaitlearn.objective`: the rollout and its cost J;
* :mod:`~quadteleop.gaitlearn.ars`: ARS (Mania, Guy and Recht 2018);
* :mod:`~quadteleop.gaitlearn.learn`: the grid, mirror symmetry, warm starts, checkpoints, pools;
* :mod:`~quadteleop.gaitlearn.report` and :mod:`~quadteleop.gaitlearn.compare`: the figures.

See docs/gaitlearn.md.
"""
