"""The FMU sources, installed as the package ``auvppc_models``.

``<Model>.py`` is the slave script of FMU ``<Model>`` (bundled as the top-level
script of that FMU, never imported from here); ``auvppc/`` (the pure core) and
``auvppc_fmi/`` (the slave template) are installed as top-level packages of
their own and bundled into every FMU.  :mod:`cosim.build` reads the scripts
from this package's directory, so a wheel builds the FMUs without a checkout.
"""
