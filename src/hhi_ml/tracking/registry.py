"""The model registry: one registered model ``decoder-<participant>``, versions, the ``production`` alias.

Whoever moves ``production`` — ``hhi-ml retrain`` after a champion/challenger comparison, or a
person with ``hhi-ml registry promote|rollback`` — is written on the version that receives it
(tags ``action``, ``by``, ``why``, ``at``, ``previous_version``), and every move is appended to
the registered model's ``alias_history`` tag: the registry is its own audit trail, on any store
(a SQLite file or a tracking server). A full history page is kept as ``alias_history.<n>``
(1, 2, … oldest first) and a new page started, so no move is ever dropped (:func:`history`).

Every move of a participant's ``production`` alias — ``registry promote``, ``registry rollback``,
a retrain's promotion — and the history append it makes are done under one per-participant
*registry write lock* (:func:`write_lock`): an ``flock`` beside a SQLite store
(``mlflow.db.registry-<participant>.lock``) or, for a tracking server or PostgreSQL store, under
``lock_dir`` keyed by the URI (:mod:`hhi_ml.locks`). It is held only for the few calls of one
move, not while a retrain trains (a person's rollback never waits for a training), so a retrain
promotes by *compare-and-set*: ``move_production(expected=v)`` moves the alias only if it still
points at ``v``, the version the challenger was compared against, and raises :class:`Moved`
otherwise. MLflow has no conditional alias update, so the lock, not the store, makes the check
and the move one step: with a server store every writer must share ``lock_dir`` (one machine, or
a shared filesystem whose ``flock`` works).

A version's provenance is read from its tags where retrain wrote them (``data_hash``, ``model``,
``delay_ms``, ``test_r2_<output>``) and from its training run otherwise (a version registered by
``hhi-ml train tracking.register=true`` carries only the run's tags and metrics).
"""

from __future__ import annotations

import getpass
import json
import os
import re
import time
from contextlib import contextmanager
from typing import Any, Iterator, Mapping

from hhi_ml.errors import HhiError
from hhi_ml.locks import StoreLock

PRODUCTION = "production"
PREFIX = "decoder-"
HISTORY = "alias_history"
HISTORY_CHARS = 4800  # MLflow's limit on a tag value is 5000 characters: a full page is archived
UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]")  # what may not appear in a lock file's name
ANY = object()  # move_production(expected=ANY): move whatever holds the alias now (a person's move)


def model_name(participant: str) -> str:
    return f"{PREFIX}{participant}"


def participant_of(name: str) -> str:
    return name.removeprefix(PREFIX)


def user() -> str:
    """Who is acting: ``$USER`` (cron and systemd set it), else the login name."""
    try:
        return os.environ.get("USER") or getpass.getuser()
    except Exception:  # no passwd entry (a container's uid)
        return f"uid{os.getuid()}"


def lock_label(kind: str, participant: str) -> str:
    """``<kind>-<participant>`` with anything a file name cannot hold replaced (a lock's label)."""
    return f"{kind}-{UNSAFE.sub('_', participant)}"


def write_lock(uri: str, participant: str, lock_dir: str | os.PathLike) -> StoreLock:
    """The lock every write of ``decoder-<participant>``'s alias and history takes (module docstring)."""
    return StoreLock(uri, lock_label("registry", participant), lock_dir)


@contextmanager
def writing(cl, participant: str, lock_dir: str | os.PathLike, timeout_s: float) -> Iterator[StoreLock]:
    """Hold ``participant``'s registry write lock on ``cl``'s store (waiting up to ``timeout_s``), else an HhiError."""
    lock = write_lock(cl.tracking_uri, participant, lock_dir)
    if not lock.acquire(timeout_s, poll_s=0.05):
        raise HhiError(f"{lock.path}: {model_name(participant)}'s registry lock stayed held for {float(timeout_s):g} s "
                       f"({lock.owner()}); another promote, rollback or retrain is moving it — try again")
    try:
        yield lock
    finally:
        lock.release()


class Moved(HhiError):
    """``production`` no longer holds the version a promotion was compared against."""

    def __init__(self, name: str, expected: str | None, now):
        self.expected, self.now = expected, now
        who = (f"{now.tags.get('action', '?')} by {now.tags.get('by', '?')} at {now.tags.get('at', '?')}: "
               f"{now.tags.get('why', '?')}") if now is not None else "alias removed"
        super().__init__(f"{name}@{PRODUCTION} is {'v' + str(now.version) if now is not None else 'unset'}, not "
                         f"{'v' + expected if expected else 'unset'} as when compared ({who})")


def client(uri: str):
    """A client for runs and registry on one store (the registry lives where the runs do).

    MLflow's global tracking URI is set too (``models:/`` URIs load through it); the global
    registry URI is left unset, so it keeps following the tracking URI that later code sets.
    """
    import mlflow

    mlflow.set_tracking_uri(uri)
    return mlflow.MlflowClient(tracking_uri=uri, registry_uri=uri)


def _missing(exc: Exception) -> bool:
    code = getattr(exc, "error_code", "") or ""
    return "RESOURCE_DOES_NOT_EXIST" in code or "INVALID_PARAMETER_VALUE" in code or "not found" in str(exc).lower()


def exists(cl, name: str) -> bool:
    try:
        cl.get_registered_model(name)
        return True
    except Exception as exc:
        if _missing(exc):
            return False
        raise


def production(cl, name: str):
    """The version holding ``production``, or None (no such model, or no alias yet)."""
    try:
        return cl.get_model_version_by_alias(name, PRODUCTION)
    except Exception as exc:
        if _missing(exc):
            return None
        raise


def versions(cl, name: str) -> list:
    """Every version of ``name``, oldest first."""
    found, token = [], None
    while True:
        page = cl.search_model_versions(f"name = '{name}'", page_token=token)
        found.extend(page)
        token = page.token
        if not token:
            break
    return sorted(found, key=lambda v: int(v.version))


def version_of_run(cl, name: str, run_id: str):
    """The version of ``name`` registered from ``run_id`` (the newest if several)."""
    mine = [v for v in versions(cl, name) if v.run_id == run_id]
    return mine[-1] if mine else None


def get_version(cl, name: str, version: int | str):
    try:
        return cl.get_model_version(name, str(version))
    except Exception as exc:
        if _missing(exc):
            known = ", ".join(str(v.version) for v in versions(cl, name)) or "none"
            raise HhiError(f"version={version}: {name} has no such version (versions: {known})") from None
        raise


def tag_version(cl, name: str, version: int | str, tags: Mapping[str, Any]) -> None:
    for key, value in tags.items():
        cl.set_model_version_tag(name, str(version), key, _text(value))


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value, sort_keys=True, default=str)
    return str(value)


def _stamp() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _held(lock: StoreLock | None, cl, name: str) -> None:
    """A move without its participant's write lock held is a bug of the caller, not a user error."""
    wanted = write_lock(cl.tracking_uri, participant_of(name), lock.path.parent if lock else ".").path
    if lock is None or not lock.held or lock.path != wanted:
        raise RuntimeError(f"moving {name}@{PRODUCTION} needs its registry write lock held (registry.writing)")


def move_production(cl, name: str, version: int | str, *, lock: StoreLock, action: str, by: str, why: str,
                    tags: Mapping[str, Any] | None = None, expected: Any = ANY) -> str | None:
    """Point ``production`` at ``version``; write who and why on it and in the model's history.

    ``lock``: ``name``'s registry write lock, held (:func:`writing`). ``expected``: the version
    (or None: no production) the alias must still hold, else :class:`Moved` and nothing is
    written — a retrain's compare-and-set. Returns the version that held the alias before.
    """
    _held(lock, cl, name)
    target = get_version(cl, name, version)
    before = production(cl, name)
    previous = str(before.version) if before is not None else None
    if expected is not ANY and previous != (None if expected is None else str(expected)):
        raise Moved(name, None if expected is None else str(expected), before)
    record = {"action": action, "by": by, "why": why, "at": _stamp(), "previous_version": previous or "none"}
    tag_version(cl, name, target.version, {**(tags or {}), **record})
    cl.set_registered_model_alias(name, PRODUCTION, target.version)
    _append_history(cl, name, {**record, "version": str(target.version)})
    return previous


def _pages(model) -> list[int]:
    """Numbers of the archived history pages, oldest first."""
    found = [key.removeprefix(HISTORY + ".") for key in (model.tags or {}) if key.startswith(HISTORY + ".")]
    return sorted(int(n) for n in found if n.isdigit())


def _parsed(text) -> list | None:
    try:
        page = json.loads(text)
    except (TypeError, ValueError):
        return None
    return page if isinstance(page, list) else None


def _page(model, key: str) -> list:
    page = _parsed(model.tags.get(key, "[]"))
    return [{"unreadable": str(model.tags.get(key))[:200]}] if page is None else page  # a tag edited by hand


def history(cl, name: str) -> list[dict]:
    """Every move of ``name``'s production alias, oldest first (archived pages, then the current one)."""
    model = cl.get_registered_model(name)
    return [event for n in _pages(model) for event in _page(model, f"{HISTORY}.{n}")] + _page(model, HISTORY)


def _append_history(cl, name: str, event: dict) -> None:
    """Append under the write lock (a read-modify-write of one tag). A full page — or one that is not
    a JSON list, edited by hand — is archived as it is, and a new page started: nothing is dropped."""
    model = cl.get_registered_model(name)
    raw = (model.tags or {}).get(HISTORY)
    current = [] if raw is None else _parsed(raw)
    if raw is not None and (current is None or len(json.dumps([*current, event])) > HISTORY_CHARS):
        cl.set_registered_model_tag(name, f"{HISTORY}.{(_pages(model) or [0])[-1] + 1}", raw)
        current = []
    cl.set_registered_model_tag(name, HISTORY, json.dumps([*current, event]))


def promote(cl, participant: str, version: int | str | None, *, by: str, why: str, lock_dir: str | os.PathLike,
            timeout_s: float) -> tuple[str, str | None]:
    """``production`` → ``version`` (default: the newest), under the write lock. Returns (version, previous)."""
    name = _known(cl, participant)
    with writing(cl, participant, lock_dir, timeout_s) as lock:
        if version is None:
            version = str(versions(cl, name)[-1].version)
        previous = move_production(cl, name, version, lock=lock, action="promote", by=by, why=why)
    return str(version), previous


def rollback(cl, participant: str, version: int | str | None, *, by: str, why: str, lock_dir: str | os.PathLike,
             timeout_s: float) -> tuple[str, str | None]:
    """``production`` back to ``version`` (default: the one that held it before the current one), under the write lock."""
    name = _known(cl, participant)
    with writing(cl, participant, lock_dir, timeout_s) as lock:
        current = production(cl, name)  # read under the lock: what is rolled back is what holds it now
        if current is None:
            raise HhiError(f"participant={participant}: {name} has no {PRODUCTION} version to roll back from")
        if version is None:
            version = _before(cl, name, participant, current)
        if str(version) == str(current.version):
            raise HhiError(f"version={version}: already {name}@{PRODUCTION}")
        get_version(cl, name, version)  # an unknown version fails before anything is written
        tag_version(cl, name, current.version, {"rolled_back_by": by, "rolled_back_why": why, "rolled_back_at": _stamp()})
        previous = move_production(cl, name, version, lock=lock, action="rollback", by=by, why=why,
                                   expected=current.version)
    return str(version), previous


def _before(cl, name: str, participant: str, current) -> str:
    """The version that held production before ``current`` (its ``previous_version``), else the next older one."""
    before = current.tags.get("previous_version")
    if before and before != "none":
        return before
    older = [str(v.version) for v in versions(cl, name) if int(v.version) < int(current.version)]
    if not older:
        raise HhiError(f"participant={participant}: {name} v{current.version} is its first version; "
                       f"nothing to roll back to (give version=N)")
    return older[-1]


def _known(cl, participant: str) -> str:
    name = model_name(participant)
    if not exists(cl, name) or not versions(cl, name):
        known = ", ".join(participant_of(n) for n in decoder_models(cl)) or "none"
        raise HhiError(f"participant={participant}: no registered model {name} (registered decoders: {known})")
    return name


def decoder_models(cl) -> list[str]:
    """Names of the registered ``decoder-*`` models, sorted."""
    names, token = [], None
    while True:
        page = cl.search_registered_models(filter_string=f"name LIKE '{PREFIX}%'", page_token=token)
        names.extend(m.name for m in page)
        token = page.token
        if not token:
            break
    return sorted(names)


def age(ms: int | None, now: float | None = None) -> str:
    """``45 s``, ``12 min``, ``5 h``, ``3 d`` since a millisecond timestamp."""
    if not ms:
        return "–"
    seconds = max(0.0, (now or time.time()) - ms / 1000)
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= size:
            return f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def describe(cl, mv) -> dict[str, Any]:
    """What ``registry list`` shows of a version: model, metrics, delay, data hash, age, who/why."""
    tags = dict(mv.tags or {})
    run_tags, run_metrics = {}, {}
    if mv.run_id:
        try:
            run = cl.get_run(mv.run_id)
            run_tags, run_metrics = dict(run.data.tags), dict(run.data.metrics)
        except Exception as exc:  # a deleted run: the version's own tags still say most
            if not _missing(exc):
                raise
    metrics = {k: float(v) for k, v in tags.items() if k.startswith("test_r2_")}
    metrics = metrics or {k: v for k, v in run_metrics.items() if k.startswith("test_r2_")}
    order = [f"test_r2_{o}" for o in tags.get("score_outputs", "").split(",") if o]
    metrics = {k: metrics[k] for k in [*[k for k in order if k in metrics], *sorted(set(metrics) - set(order))]}
    return {
        "participant": participant_of(mv.name), "name": mv.name, "version": int(mv.version),
        "model": tags.get("model") or run_tags.get("model", "?"),
        "metrics": metrics,
        "delay_ms": tags.get("delay_ms") or run_tags.get("delay_ms", "?"),
        "data_hash": tags.get("data_hash") or run_tags.get("participant_data_hash") or run_tags.get("dataset_hash", "?"),
        "created": int(mv.creation_timestamp or 0), "age": age(mv.creation_timestamp),
        "by": tags.get("by", "–"), "why": tags.get("why", "–"), "action": tags.get("action", "–"),
        "run_id": mv.run_id,
    }
