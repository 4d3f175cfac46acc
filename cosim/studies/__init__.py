"""Studies of the AUV project: each a module with a ``main(argv)`` and a thin script in ``scripts/``."""
