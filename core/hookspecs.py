"""Every sephyr hook, in one module.

Each hook receives a typed :class:`~sephyr.registry.Registry`; a plugin adds
its classes with ``register.add(cls)``, keyed by the class's stable ``name``::

    from sephyr import hookimpl

    @hookimpl
    def sephyr_register_hyperplane_backends(register):
        register.add(MyBackend)

Plugins are found through the ``sephyr`` entry-point group (built-ins too).
"""

from __future__ import annotations

import pluggy

PROJECT = "sephyr"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def sephyr_register_hyperplane_backends(register) -> None:
    """Add :class:`~sephyr.interfaces.HyperplaneBackend` classes (LS-SVM, QP-SVM, ...)."""


@hookspec
def sephyr_register_broad_phase_backends(register) -> None:
    """Add :class:`~sephyr.interfaces.BroadPhaseBackend` classes (exact distance between primitives)."""


@hookspec
def sephyr_register_transcriptions(register) -> None:
    """Add :class:`~sephyr.interfaces.Transcription` classes (OCP to NLP)."""


@hookspec
def sephyr_register_formulations(register) -> None:
    """Add :class:`~sephyr.interfaces.Formulation` classes (how collision constraints enter the NLP)."""


@hookspec
def sephyr_register_nlp_solvers(register) -> None:
    """Add :class:`~sephyr.interfaces.NLPSolver` classes (Ipopt, ...)."""


@hookspec
def sephyr_register_robots(register) -> None:
    """Add :class:`~sephyr.interfaces.Robot` classes (dynamics, cost, collision primitives)."""


@hookspec
def sephyr_register_initial_guesses(register) -> None:
    """Add :class:`~sephyr.interfaces.InitialGuesser` classes (where a cold solve begins: a line, a global path)."""


@hookspec
def sephyr_register_scenarios(register) -> None:
    """Add :class:`~sephyr.interfaces.Scenario` classes (start, goal, obstacles)."""


@hookspec
def sephyr_register_executors(register) -> None:
    """Add :class:`~sephyr.interfaces.Executor` classes (where study cases run: local processes, Dask, ...)."""
