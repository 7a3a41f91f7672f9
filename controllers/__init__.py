"""Controller algorithms (cores, no FMI) and their FMU facades (``*_fmu.py``)."""
