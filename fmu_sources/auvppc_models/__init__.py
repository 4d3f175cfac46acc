"""The FMU slave scripts, one per FMU: ``<Model>.py`` is the top-level script of
FMU ``<Model>`` (bundled with the pure core :mod:`auvppc` and the slave template
:mod:`auvppc_fmi`, the two folders beside this one). :mod:`cosim.build` reads the
scripts from this package's directory, so an installed wheel builds the FMUs
without a checkout.
"""
