"""Robust verdicts: the loops' verdicts under the identification's uncertainty (docs/robust.md).

:mod:`.uncertainty` the uncertain drive model and its draws, :mod:`.lti` batched state-space
algebra, :mod:`.loops` the speed and torque loops built for a batch of drives, :mod:`.verdicts`
the verdict numbers of a batch, :mod:`.montecarlo` the draws on dask.distributed,
:mod:`.linearised` the delta method, :mod:`.worstcase` the box (vertices, optimisation,
Kharitonov), :mod:`.artifact` robust.json as a typed artifact (:class:`.artifact.RobustArtifact`).

Imports nothing itself; its modules may import numpy, scipy, dask.distributed,
:mod:`design.drive` and :mod:`sysid`.
"""
