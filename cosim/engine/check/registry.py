"""The checklist as data: one :class:`Check` per item, one :class:`Outcome` per
check and FMU.

A check has a stable id (``group.name``, the key of ``--only`` and of the
reports), a title, a class (:data:`REQUIRED`: a "shall" or "must" of the
standard on the FMU's side, whose failure is non-compliance; :data:`ADVISORY`:
robustness beyond the standard, or behaviour the standard leaves to the
importer, whose failure is only a ``warn``), the clause of FMI 2.0.4 and of
FMI 3.0 it rests on with the clause's words quoted, an applicability
predicate on the model (capability flags, variables) and a body.  Static
bodies read the model description in the checker's own process (they run no
FMU code, so they cannot crash it); every other body runs in a child process
(:mod:`.runner`), where a crash is evidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Optional

__all__ = ["Check", "Outcome", "PASS", "FAIL", "WARN", "SKIPPED", "NA", "STATUSES", "REQUIRED", "ADVISORY",
           "CLASSES", "REGISTRY", "register", "select"]

PASS, FAIL, WARN, SKIPPED, NA = "pass", "fail", "warn", "skipped", "n/a"
#: every status an outcome can have; "fail": a required check failed (not
#: compliant); "warn": an advisory check did not pass (never a failure unless
#: ``--strict``); "skipped": the check applies but could not run (a missing
#: option, the baseline run it builds on fails, or the FMU ended the
#: simulation itself before the check's run was long enough: see its
#: evidence); "n/a": the FMU does not claim what the check tests, or the check
#: has no meaning in the FMU's FMI version.
STATUSES = (PASS, FAIL, WARN, SKIPPED, NA)
#: the two classes of verdict
REQUIRED, ADVISORY = "required", "advisory"
CLASSES = (REQUIRED, ADVISORY)


@dataclass
class Outcome:
    """The result of one check on one FMU.

    Attributes
    ----------
    status
        One of :data:`STATUSES`.
    evidence
        What was observed, in a sentence or two (values, times, statuses).
    call
        The FMI call that showed it, e.g. ``"fmi2DoStep(0.01, 0.01) -> fmi2OK"``.
    note
        A remark that does not change the status (e.g. the standard names
        another status than the one returned).
    details
        Structured extras (lists of cases, measured figures).
    """

    status: str
    evidence: str
    call: str = ""
    note: str = ""
    details: dict = field(default_factory=dict)
    seconds: float = 0.0

    def to_json(self) -> dict:
        return {"status": self.status, "evidence": self.evidence, "call": self.call, "note": self.note,
                "details": self.details, "seconds": round(self.seconds, 3)}

    @classmethod
    def from_json(cls, d: dict) -> "Outcome":
        return cls(d["status"], d.get("evidence", ""), d.get("call", ""), d.get("note", ""),
                   d.get("details") or {}, float(d.get("seconds", 0.0)))


@dataclass(frozen=True)
class Check:
    """One item of the checklist.

    Parameters
    ----------
    id
        Stable identifier ``group.name``.
    title
        What is checked, in a few words.
    clause
        The FMI 2.0.4 clause it rests on, e.g. ``"FMI 2.0.4 §4.2.4 state machine"``.
    klass
        :data:`REQUIRED` or :data:`ADVISORY`.
    quote
        The clause's words (FMI 2.0.4), quoted in report.md and docs/check.md.
    clause3, quote3
        The same for FMI 3.0 ("" where the check has no 3.0 meaning).
    na3
        Why the check has no meaning for an FMI 3.0 FMU (its outcome is then
        ``n/a`` with this reason); None if it applies.
    warn
        What a ``warn`` of an advisory check means, in a sentence.
    probe
        True for a probe that may hang (a call the standard leaves undefined):
        its child runs with ``Options.probe_timeout`` and a timeout is a
        ``warn`` "did not return within N s".
    applies
        ``applies(model, options) -> None`` if the check applies, else the
        reason why not (the outcome is then ``n/a``, or ``skipped`` when
        ``missing_option`` says an option is missing).
    static
        ``static(model, options) -> Outcome``, run in the checker's process;
        None for a check run in a child process by its id
        (:data:`.dynamic.BODIES`).
    """

    id: str
    title: str
    clause: str
    applies: Callable[[Any, Any], Optional[str]] = lambda model, opts: None
    static: Optional[Callable[[Any, Any], Outcome]] = None
    missing_option: Callable[[Any, Any], Optional[str]] = lambda model, opts: None
    klass: str = REQUIRED
    quote: str = ""
    clause3: str = ""
    quote3: str = ""
    na3: Optional[str] = None
    warn: str = ""
    probe: bool = False

    def __post_init__(self):
        if self.klass not in CLASSES:
            raise ValueError(f"check {self.id}: class {self.klass!r} is not one of {CLASSES}")
        if not self.quote:
            raise ValueError(f"check {self.id}: no quoted clause")
        if self.klass == ADVISORY and not self.warn:
            raise ValueError(f"check {self.id}: an advisory check must say what its warn means")


#: id -> Check, filled by :func:`register` in .static and .dynamic.
REGISTRY: dict[str, Check] = {}


def register(check: Check) -> Check:
    if check.id in REGISTRY:
        raise ValueError(f"check id {check.id!r} registered twice")
    REGISTRY[check.id] = check
    return check


def select(only: Optional[list[str]] = None) -> list[Check]:
    """The checks to run, sorted by id; ``only`` is a list of ids or groups (``sequence``)."""
    ids = sorted(REGISTRY)
    if not only:
        return [REGISTRY[i] for i in ids]
    chosen, unknown = [], []
    for item in only:
        hits = [i for i in ids if i == item or i.startswith(item + ".")]
        if not hits:
            unknown.append(item)
        chosen += hits
    if unknown:
        raise ValueError(f"--only: unknown check(s) {unknown}; the checks are: {', '.join(ids)}")
    return [REGISTRY[i] for i in sorted(set(chosen))]
