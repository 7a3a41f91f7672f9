"""aicosim: adaptive inverse tracking controllers as FMUs, closed loops as SSPs.

This package holds the co-simulation master (loading, ordering, stepping,
observing), the FMU/SSP build and the CLI; its subpackages
:mod:`aicosim.controllers` and :mod:`aicosim.plants` hold the models.  Two of
its modules, :mod:`aicosim.core` and :mod:`aicosim.facade`, are also bundled
into every FMU; this ``__init__`` therefore imports nothing but the standard
library, so that an FMU can import those two without pulling in the master
and its dependencies.

In the repository the models live in the top-level folders ``controllers/``
and ``plants/``; installed (and inside an FMU) they are the folders
``aicosim/controllers`` and ``aicosim/plants`` (``pyproject.toml`` maps them).
In a checkout run from its folder or ``PYTHONPATH`` the code below makes the
top-level folders these two subpackages, so that one import name works in
every layout.
"""

__version__ = "0.1.0"


def _checkout_subpackages() -> None:
    import importlib.util
    import os
    import sys

    here = os.path.dirname(os.path.abspath(__file__))
    for name in ("controllers", "plants"):
        full = f"{__name__}.{name}"
        folder = os.path.join(os.path.dirname(here), name)
        init = os.path.join(folder, "__init__.py")
        if full in sys.modules or os.path.isdir(os.path.join(here, name)) or not os.path.isfile(init):
            continue   # installed layout (or already set up)
        spec = importlib.util.spec_from_file_location(full, init, submodule_search_locations=[folder])
        module = importlib.util.module_from_spec(spec)
        sys.modules[full] = module
        spec.loader.exec_module(module)
        globals()[name] = module


_checkout_subpackages()
