"""aicosim: adaptive inverse tracking controllers as FMUs, closed loops as SSPs.

This package holds the co-simulation master (loading, ordering, stepping,
observing), the FMU/SSP build and the CLI.  Two of its modules,
:mod:`aicosim.core` and :mod:`aicosim.facade`, are also bundled into every
FMU; this ``__init__`` therefore imports nothing, so that an FMU can import
those two without pulling in the master and its dependencies.
"""

__version__ = "0.1.0"
