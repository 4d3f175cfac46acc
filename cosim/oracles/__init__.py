"""Independent oracles for the co-simulation: the same core in one plain loop (:mod:`.monolithic`) and the
closed loop written a second time in numpy/scipy (:mod:`.reference`). See docs/verification.md."""
