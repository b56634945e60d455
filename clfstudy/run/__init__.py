"""Running a study: one case, the batches, the backends, resume, refinement and sensitivity.

Modules: :mod:`.pipeline` (one case: both runs, their rows, the pair's metrics),
:mod:`.batches` (the batch plan), :mod:`.budget` (the free-space budget), :mod:`.preload` (what
the loky workers' fork server loads first), :mod:`.executors` (one batch in a worker, the
backends), :mod:`.recompute` (trajectories of a study that stored none, computed again on
demand), :mod:`.refine` and :mod:`.sensitivity` (boundary refinement and sensitivity over a
study's tables), :mod:`.search` (the search for the worst case as rounds of cases, its
``search.json``) and :mod:`.runner` (the batches of a study, resume, the manifest, progress events).
"""
