"""The one outcome vocabulary of the studies: how a run ended, and the words each study used before.

:class:`Outcome` is what :func:`cosim.studies.runner.classify` returns for
every run of verification, a campaign, a comparison or an ad-hoc study; its
docstring maps each word to the words the four studies used before the study
runner, and :data:`CAMPAIGN_WORDS` to those the campaign table keeps writing
(rows on disk, ``--resume`` and the campaign summaries use them).
"""

from __future__ import annotations

from enum import Enum
from typing import Mapping

__all__ = ["Outcome", "CAMPAIGN_WORDS"]


class Outcome(str, Enum):
    """How a run ended: the one vocabulary of every study.

    =================  =====================================================  ===============  ==========================
    outcome            meaning                                                campaign (table)  before, elsewhere
    =================  =====================================================  ===============  ==========================
    ``completed``      reached its stop time; the controller's own funnel     ``pass``          verify ``held``; compare
                       record (when it has one) shows no exit                                   ``completed``
    ``funnel_exit``    left its funnel: an exit episode or a peak |xi| >= 1   ``funnel-exit``   verify ``LEFT THE FUNNEL``
                       at the end, or the strict controller's stop
    ``init_failure``   an FMU refused to start (no step taken)                ``init-failed``   remus-fins ``init_error``
    ``fmu_failure``    an FMU failed during the run                           ``sim-failed``    verify/compare ``error``
    ``invalid``        the system description was refused before any FMU      ``invalid``       verify ``error``
                       was loaded
    ``error``          the study's own code raised (a bug; the text is kept)  ``error``         remus-fins ``error``
    ``crashed``        the worker process died twice running the case         ``crashed``       compare plants, remus-fins:
                                                                                               the whole study was lost
    =================  =====================================================  ===============  ==========================
    """

    COMPLETED = "completed"
    FUNNEL_EXIT = "funnel_exit"
    INIT_FAILURE = "init_failure"
    FMU_FAILURE = "fmu_failure"
    INVALID = "invalid"
    CRASHED = "crashed"
    ERROR = "error"

    @property
    def campaign_word(self) -> str:
        """The word of the campaign table's ``outcome`` column (:data:`CAMPAIGN_WORDS`)."""
        return CAMPAIGN_WORDS[self]


#: The campaign table's words (kept: campaign rows on disk and their summaries use them).
CAMPAIGN_WORDS: Mapping[Outcome, str] = {
    Outcome.COMPLETED: "pass", Outcome.FUNNEL_EXIT: "funnel-exit", Outcome.INIT_FAILURE: "init-failed",
    Outcome.FMU_FAILURE: "sim-failed", Outcome.INVALID: "invalid", Outcome.CRASHED: "crashed",
    Outcome.ERROR: "error"}
