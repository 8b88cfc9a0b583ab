"""One mapping from the teaching stores' errors to HTTP answers (used by the routers of issue 14).

==========================================================  ======
error                                                       status
==========================================================  ======
TakeNotFound, PairNotFound, VersionNotFound, JobNotFound    404
TakeBusy, JobBusy                                           409
PairError, ModelRejected                                    their ``status`` (409, 413, 422)
LabelError, FormatError and other ValueError                422
ActivationError                                             503
==========================================================  ======
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from fastapi import HTTPException

from ..jobs import JobBusy, JobNotFound
from ..pairs import PairError, PairNotFound
from ..registry import ModelRejected, VersionNotFound
from ..takes import TakeBusy, TakeNotFound

_KINDS = {TakeNotFound: "take", PairNotFound: "pair", VersionNotFound: "model version",
          JobNotFound: "training job"}


@contextmanager
def http_errors() -> Iterator[None]:
    """Turn a store's error raised inside the block into an :class:`HTTPException`."""
    from ..teach import ActivationError

    try:
        yield
    except tuple(_KINDS) as exc:
        name = repr(exc.args[0])[:80] if exc.args else "?"
        raise HTTPException(404, f"no such {_KINDS[type(exc)]}: {name}") from None
    except (TakeBusy, JobBusy) as exc:
        raise HTTPException(409, str(exc)) from None
    except (PairError, ModelRejected) as exc:
        raise HTTPException(exc.status, str(exc)) from None
    except ActivationError as exc:
        raise HTTPException(503, str(exc)) from None
    except ValueError as exc:  # LabelError, FormatError, bad values
        raise HTTPException(422, str(exc)[:400]) from None
