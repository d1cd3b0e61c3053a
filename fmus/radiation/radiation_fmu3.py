"""FMI 3.0 façade of the radiation model: the FMI 2.0 façade (radiation_fmu.py: its variable table and its methods)
hosted by pythonfmu3 (spacecosim_fmukit.fmi3), so that both FMUs compute the same numbers from one declaration.
"""

from pythonfmu3 import Fmi3Slave
from spacecosim_fmukit.fmi3 import Fmi3Facade


class SpacecosimRadiation(Fmi3Facade, Fmi3Slave):
    facade_module = "radiation_fmu"  # its SpacecosimRadiation, imported at instantiation
