"""Plant and lab-hardware models (algorithm cores, no FMI) and their FMU facades (``*_fmu.py``).

Cores are plain classes with explicit state and a ``step`` method; facades map
FMI variables onto them (see :mod:`aicosim.facade`).  Signal sources live
here too: a reference generator is lab equipment like a DAQ card.
"""
