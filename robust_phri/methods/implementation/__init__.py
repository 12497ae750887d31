"""From a chosen design to the robot: discrete filters and the loop they implement.

One module per concept: :mod:`.filters` (the filter value), :mod:`.integer`
(ZOH, Tustin, Euler), :mod:`.oustaloup`, :mod:`.grunwald`, :mod:`.cfe`,
:mod:`.realise` (method dispatch), :mod:`.controller` (the sampled-data
loop), :mod:`.verify` (ρ, C, stability vs the ideal), :mod:`.auto` and
:mod:`.implement` (the public entry point), :mod:`.stored` (a controller.json
read back, for :func:`robust_phri.methods.simulation.simulate`).
"""

from .filters import DiscreteFilter
from .implement import ImplementationResult, implement
from .realise import realise
from .verify import Verification, verify

__all__ = ["DiscreteFilter", "ImplementationResult", "Verification", "implement", "realise", "verify"]
