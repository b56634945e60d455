"""The simulation: the aircraft, its two plant models, the control law, the wind and the compiled engine.

Modules, in the order they import each other: :mod:`._numba_cache` (where the compiled kernels
are kept), :mod:`.aircraft` (the nominal case and :class:`~clfstudy.sim.aircraft.CaseParams`),
:mod:`.wind` (gusts and Dryden turbulence), :mod:`.model` (the plant (1) with (2) or (3)),
:mod:`.control` (phi, laws (10) and (12), the limits, the trim), :mod:`.dop853` and :mod:`.dp5`
(the methods' tableaux, steps and dense output), :mod:`.columns` (the trajectory columns in one
compiled pass), :mod:`.engine` (the compiled integrator and the run loop), :mod:`.rhs` (the
compiled right-hand side for other integrators), :mod:`.canonical` (the canonical error
dynamics' Jacobian), :mod:`.zerodyn` (the speed's zero dynamics), :mod:`.linear` (the frozen-time linearisation of a
closed loop at its own state), :mod:`.margins` (its loop-at-a-time stability margins) and
:mod:`.reference` (the same equations through SciPy, an independent check).  Nothing here reads or writes files of a study.
"""
