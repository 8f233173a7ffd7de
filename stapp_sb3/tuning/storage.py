"""Where a study lives, and what happens to the trials of workers that died.

- No URL: an Optuna journal file ``<log_dir>/optuna/<study>.journal`` (``JournalFileBackend`` with an
  ``open(O_EXCL)`` lock), shared by the worker processes of one machine. ``--storage PATH.journal`` names another.
- ``sqlite:///...``, ``postgresql://...``, ``mysql://...``: ``RDBStorage`` with a heartbeat; a trial whose heartbeat
  stops for ``grace_period`` seconds becomes FAIL and ``RetryHeartbeatStaleTrialCallback`` (Optuna >= 4.9's
  name for ``RetryFailedTrialCallback``) enqueues it again. Several
  machines run the same command against one server.

Journal files have no heartbeat, so a worker records its host, pid and process start time in the trial's user
attributes; ``fail_dead_worker_trials`` turns RUNNING trials of this host whose process is gone into FAIL and
enqueues their parameters again (at most ``max_retry`` times per original trial).
"""

from __future__ import annotations

import importlib.util
import os
import socket
import warnings
from pathlib import Path
from typing import Any

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.storages.journal import JournalFileBackend, JournalFileOpenLock
from optuna.trial import FrozenTrial, TrialState

RDB_SCHEMES = ("sqlite", "postgresql", "postgres", "mysql")


def journal_path(study_name: str, log_dir: str | Path) -> Path:
    return Path(log_dir) / "optuna" / f"{study_name}.journal"


def redacted(url: str) -> str:
    """``url`` without its password, for error messages."""
    scheme, separator, rest = url.partition("://")
    if not separator or "@" not in rest:
        return url
    credentials, _, host = rest.rpartition("@")
    user = credentials.split(":", 1)[0]
    return f"{scheme}://{user}:***@{host}" if ":" in credentials else url


def sqlalchemy_url(url: str) -> str:
    """``url`` with a driver SQLAlchemy can load: ``postgres://`` is spelled ``postgresql://``, and a plain
    ``postgresql://`` uses psycopg2 (our ``postgres`` extra) where psycopg 3, SQLAlchemy 2.1's default, is absent."""
    scheme, separator, rest = url.partition("://")
    if scheme not in ("postgres", "postgresql"):
        return url
    if importlib.util.find_spec("psycopg") is None and importlib.util.find_spec("psycopg2") is not None:
        return f"postgresql+psycopg2{separator}{rest}"
    return f"postgresql{separator}{rest}"


def open_storage(
    url: str | None, study_name: str, log_dir: str | Path, heartbeat_interval: int, grace_period: int, max_retry: int
) -> BaseStorage:
    """The storage of ``url`` (None: the study's journal file under ``log_dir``); ValueError naming a bad URL."""
    if url is None or (url.endswith(".journal") and "://" not in url):
        path = journal_path(study_name, log_dir) if url is None else Path(url)
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path), lock_obj=JournalFileOpenLock(str(path))))
    scheme = url.partition("://")[0].split("+")[0]
    if "://" not in url or scheme not in RDB_SCHEMES:
        raise ValueError(
            f"--storage {redacted(url)}: expected a path ending in .journal or a URL "
            f"{', '.join(s + '://...' for s in RDB_SCHEMES)}"
        )
    try:
        with warnings.catch_warnings():  # heartbeats are experimental in Optuna; we rely on them on purpose
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return RDBStorage(
                sqlalchemy_url(url),
                heartbeat_interval=heartbeat_interval,
                grace_period=grace_period,
                heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=max_retry),
                engine_kwargs={"pool_pre_ping": True},
            )
    except Exception as error:  # sqlalchemy and driver errors differ by backend; all mean "cannot use this URL"
        raise ValueError(
            f"--storage {redacted(url)}: cannot open ({type(error).__name__}: "
            f"{str(error).splitlines()[0] if str(error) else 'no detail'})"
        ) from None


def process_start_time(pid: int) -> str | None:
    """Clock ticks since boot at which ``pid`` started (Linux ``/proc``), telling a reused pid from its first owner."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def worker_identity() -> dict[str, Any]:
    return {"host": socket.gethostname(), "pid": os.getpid(), "start": process_start_time(os.getpid())}


def is_alive(worker: dict[str, Any]) -> bool:
    """Whether the worker process of this host recorded as ``worker`` still runs."""
    try:
        os.kill(int(worker["pid"]), 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by another user
    start = process_start_time(int(worker["pid"]))
    return worker.get("start") is None or start is None or start == worker["start"]


def fail_dead_worker_trials(study: optuna.Study, storage: BaseStorage, max_retry: int) -> list[FrozenTrial]:
    """RUNNING trials of ``study`` (kept in ``storage``) whose worker on this host is gone become FAIL; each is
    enqueued again unless it was already retried ``max_retry`` times. Returns the trials failed here."""
    study_id = storage.get_study_id_from_name(study.study_name)
    host = socket.gethostname()
    failed = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        worker = trial.user_attrs.get("worker")
        if worker is None or worker.get("host") != host or is_alive(worker):
            continue
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
        try:
            storage.set_trial_system_attr(trial_id, "fail_reason", f"worker pid {worker['pid']} on {host} died")
            storage.set_trial_state_values(trial_id, TrialState.FAIL)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue  # another process on this host handled it first
        failed.append(trial)
        retries = int(trial.user_attrs.get("retries", 0))
        if retries < max_retry:
            root = trial.user_attrs.get("retry_of", trial.number)
            study.enqueue_trial(dict(trial.params), user_attrs={"retry_of": root, "retries": retries + 1})
    return failed
