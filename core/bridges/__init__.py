"""sephyr's decoupled hyperplanes inside an OCP the user wrote: CasADi ``Opti`` (:mod:`.opti`), rockit (:mod:`.rockit`).

The user keeps their own dynamics, costs, constraints and transcription; a
bridge adds the collision rows, keeps their planes updated between the
solver's iterations with sephyr's engine, and certifies the solution by exact
geometry (docs/bridges.md).
"""

from .opti import BridgeSolution, OptiBridge
from .rockit import RockitBridge, coupled_rockit

__all__ = ["BridgeSolution", "OptiBridge", "RockitBridge", "coupled_rockit"]
