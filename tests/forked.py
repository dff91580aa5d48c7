"""Independent slow sub-cases of one test run side by side in forked children.

The suite runs in one pytest process, which leaves the second core of a 2-core machine idle; a
test made of independent CPU-bound cases (closed loops, long replays) hands them to
:func:`fork_map`, which runs ``workers`` of them at once in ``os.fork`` children of the test
process. A fork inherits the interpreter with everything the test has built (models, compiled
functions), so a case starts at once, unlike a fresh interpreter (3-5 s of imports), and the
results are the ones the same calls give in the test process. Exceptions (failed assertions
included) come back to the test and are raised there, chained to a :class:`ForkedCaseError`
that holds the child's traceback. :func:`fork_tests` does this for whole tests of a module.

The gain needs an idle core: on a machine whose cores are already taken the cases cost the same
CPU and wall as one after the other.
"""

from __future__ import annotations

import os
import pickle
import selectors
import signal
import traceback
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

T = TypeVar("T")
R = TypeVar("R")


class ForkedCaseError(RuntimeError):
    """A forked case raised an exception that could not be sent back, or died without an answer."""


def _child(fn: Callable[[Any], Any], item: Any, fd: int) -> None:
    """Run one case and send ``(ok, value)`` down ``fd``; never returns (``os._exit``), so the
    child runs none of pytest's teardown or atexit handlers."""
    code = 0
    try:
        try:
            payload = pickle.dumps((True, fn(item)))
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the test
            text = "".join(traceback.format_exception(exc))
            try:
                raised = pickle.dumps(exc)
            except Exception:  # noqa: BLE001 - an exception that does not pickle
                raised = None
            payload = pickle.dumps((False, (raised, text)))
        with os.fdopen(fd, "wb") as out:
            out.write(payload)
    except BaseException:  # noqa: BLE001 - the parent reports the missing answer
        code = 1
    finally:
        os._exit(code)


def idle_cores(most: int = 2) -> int:
    """Cores [-] this test can have beside itself, from the 1-minute load average less this
    process: at least 1, at most ``most``. For cases with a wall-clock deadline (an NMPC
    rejecting late solves), which must not run side by side on a machine already busy."""
    busy = os.getloadavg()[0] - 1.0
    return max(1, min(most, (os.cpu_count() or 1) - round(max(busy, 0.0))))


def fork_map(fn: Callable[[T], R], items: Iterable[T], workers: int = 2,
             return_exceptions: bool = False) -> list[R | BaseException]:
    """``[fn(item) for item in items]``, computed in forked children, ``workers`` at a time.

    Parameters
    ----------
    fn : callable
        One case; its result must pickle. It runs in a child, so what it changes in objects it
        shares with the test stays in the child.
    items : iterable
        The cases' arguments.
    workers : int
        Children running at once [-]; the machine's cores.
    return_exceptions : bool
        Put a failed case's exception in its place in the list instead of raising it, for a
        module-scoped fixture that runs the cases of several parametrised tests: each test then
        raises only its own (:func:`outcome`).

    Returns
    -------
    list
        The results in the order of ``items``; the exception is raised from (or, with
        ``return_exceptions``, returned with its ``__cause__`` set to) a
        :class:`ForkedCaseError` that holds the child's traceback.

    Raises
    ------
    BaseException
        Without ``return_exceptions``, the first (in order of ``items``) failed case's.
    """
    cases = list(enumerate(items))
    results: dict[int, tuple[bool, Any]] = {}
    running: dict[int, tuple[int, int, bytearray]] = {}  # fd -> (index, pid, data)
    selector = selectors.DefaultSelector()
    try:
        while cases or running:
            while cases and len(running) < workers:
                index, item = cases.pop(0)
                read, write = os.pipe()
                pid = os.fork()
                if pid == 0:
                    os.close(read)
                    _child(fn, item, write)
                os.close(write)
                running[read] = (index, pid, bytearray())
                selector.register(read, selectors.EVENT_READ)
            for key, _ in selector.select():
                index, pid, data = running[key.fd]
                chunk = os.read(key.fd, 1 << 20)
                if chunk:
                    data.extend(chunk)
                    continue
                selector.unregister(key.fd)
                os.close(key.fd)
                del running[key.fd]
                _, status = os.waitpid(pid, 0)
                if data:
                    results[index] = pickle.loads(bytes(data))
                else:
                    results[index] = (False, (None, f"case {index} died without an answer "
                                                    f"(wait status {status})"))
    finally:
        for fd, (_, pid, _) in running.items():
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            os.close(fd)
        selector.close()
    out = []
    for index in range(len(results)):
        ok, value = results[index]
        if ok:
            out.append(value)
            continue
        raised, text = value
        where = ForkedCaseError(f"forked case {index}:\n{text}")
        try:
            exc = pickle.loads(raised) if raised is not None else where
        except Exception:  # noqa: BLE001 - pickled, but its class cannot be rebuilt from args
            exc = where
        if exc is not where:
            exc.__cause__ = where
        if not return_exceptions:
            raise exc
        out.append(exc)
    return out


def outcome(value: R | BaseException) -> R:
    """A result of ``fork_map(..., return_exceptions=True)``, or its exception raised."""
    if isinstance(value, BaseException):
        raise value
    return value


def case_key(item: Any) -> tuple[str, tuple]:
    """``(test function name, parameter values)`` of a collected test (``request.node``)."""
    callspec = getattr(item, "callspec", None)
    return item.originalname, tuple(callspec.params.values()) if callspec else ()


def fork_tests(request: Any, bodies: dict[str, Callable[..., None]],
               workers: int = 2) -> dict[tuple[str, tuple], Any]:
    """Outcomes of the tests of ``request``'s module named in ``bodies`` that pytest selected,
    by :func:`case_key`: each test's body (``bodies[name](*params)``, assertions included) run
    through :func:`fork_map` with ``return_exceptions``, in the order of ``bodies`` (the longest
    first packs two workers best). For a module-scoped fixture; each test then calls
    ``outcome(fixture[case_key(request.node)])`` and fails with its own body's exception."""
    keys = [case_key(item) for item in request.session.items
            if item.path == request.path and item.originalname in bodies]
    order = list(bodies)
    keys.sort(key=lambda key: order.index(key[0]))
    runs = fork_map(lambda key: bodies[key[0]](*key[1]), keys, workers,
                    return_exceptions=True)
    return dict(zip(keys, runs))
