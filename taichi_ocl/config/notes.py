"""What loading a case warned of: noted on the case (a run's file records it with the run's own
warnings), and said or left unsaid.

A file's warnings were said on the terminal as it loaded, but a run of the case loaded first
(the command line's, a script's ``simulate(load_case(...))``) stored none of them in its file,
so ``Results.warnings`` lacked what the screen showed (a designer's trial). And a sweep loads
its base file again and again (planning, each worker, the summary): the base's warning was said
eight times for one sweep. The filter below sits on the loggers of the modules that read
files: within ``noting()`` it notes every warning, within ``quietly()`` it keeps them off the
terminal (said once already)."""

from __future__ import annotations

import contextlib
import contextvars
import logging

_NOTED: contextvars.ContextVar[list | None] = contextvars.ContextVar("load_notes", default=None)
_QUIET: contextvars.ContextVar[bool] = contextvars.ContextVar("quiet_load", default=False)

#: the loggers of the modules that read and check files
LOGGERS = ("taichi_ocl.config.files", "taichi_ocl.config.case", "taichi_ocl.config.schema")


class _LoadNotes(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        noted = _NOTED.get()
        if noted is not None:
            noted.append(record.getMessage())
        return not _QUIET.get()


_FILTER = _LoadNotes()
for _name in LOGGERS:
    logging.getLogger(_name).addFilter(_FILTER)


@contextlib.contextmanager
def noting():
    """The warnings said while the block loads files (a list, filled as they come)."""
    notes: list[str] = []
    token = _NOTED.set(notes)
    try:
        yield notes
    finally:
        _NOTED.reset(token)


@contextlib.contextmanager
def quietly():
    """Load without saying the warnings again (they are still noted on the case)."""
    token = _QUIET.set(True)
    try:
        yield
    finally:
        _QUIET.reset(token)


def note(case, notes) -> None:
    """Note the load's warnings on the case (a frozen object: set as ``mark_said`` does)."""
    object.__setattr__(case, "_load_warnings", tuple(dict.fromkeys(notes)))


def load_warnings(case) -> tuple[str, ...]:
    """The warnings noted on the case as it loaded (none for a case built otherwise)."""
    return getattr(case, "_load_warnings", ())
