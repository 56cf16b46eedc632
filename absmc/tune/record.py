"""The study's record: Optuna's RDB storage on SQLite in the output folder (§13.3).

Each evaluated candidate is a trial of the study ``absmc-tune`` in ``OUT/study.db``, its
params the factors, its value the score, its user attributes its candidate number, its
feasibility and each trial's cost. A candidate is written once, complete, when its trials
are in (one transaction: Optuna's enqueue, ask, attribute writes and tell were four and
cost 3 × more, about 13 % of a small tune's trials, scripts/benchmark.py), by the
record's writer thread while the next batch runs on the cluster (a write is Optuna's and
SQLAlchemy's work of tens of milliseconds, against a UR5 trial of some 0.15 s); closing
the record waits for every write, also after an interruption. A candidate an
interruption cut short is not in the record and is evaluated anew. A trial some other
writer left RUNNING is marked FAIL when the study is opened. The record is what a resumed
study reads; which candidate comes next is the sampler's, replayed from the record
(:mod:`absmc.tune.study`).
"""

from __future__ import annotations

import json
import queue
import sqlite3
import threading
from pathlib import Path

from absmc.errors import ConfigurationError, OutputError
from absmc.tune.config import TuneConfig

#: The study's name in its database.
STUDY_NAME = "absmc-tune"
#: The study's database file in the output folder.
DATABASE = "study.db"


def _optuna():
    """Optuna, quiet: its per-trial log lines are the tuner's to report."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


class Record:
    """The study in the database ``path``, checked to be ``config``'s; RUNNING ones failed.

    Args:
        path: The database file (created with the study if missing).
        config: The tune; a study of another identity (:meth:`TuneConfig.identity`) in
            the file is refused.

    Attributes:
        study: The Optuna study (read it before the first :meth:`add`, or after
            :meth:`flush`).

    Raises:
        ConfigurationError: The file holds a study of another tune.
        OutputError: The file is not a database Optuna can open.
    """

    def __init__(self, path: Path, config: TuneConfig):
        self._writes: queue.Queue = queue.Queue()
        self._writer: threading.Thread | None = None
        self._failed: BaseException | None = None
        optuna = _optuna()
        try:
            self._storage = optuna.storages.RDBStorage(f"sqlite:///{path}")
            self.study = optuna.create_study(storage=self._storage, study_name=STUDY_NAME,
                                             direction="minimize", load_if_exists=True,
                                             sampler=optuna.samplers.RandomSampler(seed=0))
        except Exception as exc:  # sqlalchemy's or Optuna's: the file is no study of ours
            raise OutputError(f"cannot open the study {path}: {type(exc).__name__}: {exc}"
                              ) from None
        try:
            if self.study.user_attrs.get("identity") is None:
                self.study.set_user_attr("identity", _identity(config))
            _check_identity(self.study, config, path)
            _fail_running(self.study)
        except BaseException:
            self.close()
            raise

    def add(self, number: int, distributions: dict, entry: dict) -> None:
        """Write candidate ``number`` (:func:`add`) in the writer thread, in order.

        Raises:
            OutputError: An earlier write failed.
        """
        self._raise_failed()
        if self._writer is None:
            self._writer = threading.Thread(target=self._write, name="absmc-tune-record",
                                            daemon=True)
            self._writer.start()
        self._writes.put((number, distributions, entry))

    def flush(self) -> None:
        """Wait until every candidate given to :meth:`add` is written.

        Raises:
            OutputError: A write failed (the candidates after it are not written).
        """
        self._writes.join()
        self._raise_failed()

    def close(self) -> None:
        """Write what is pending, then release the database (before it is copied or moved).

        Raises:
            OutputError: A write failed.
        """
        try:
            if self._writer is not None:  # it writes what is queued, then stops at None
                self._writes.put(None)
                self._writer.join()
                self._writer = None
        finally:
            self._storage.engine.dispose()
        self._raise_failed()

    def _write(self) -> None:
        """The writer thread: each queued candidate into the study, until ``None``."""
        while (item := self._writes.get()) is not None:
            try:
                if self._failed is None:
                    add(self.study, *item)
            except BaseException as exc:  # reported by the next add, flush or close
                self._failed = exc
            finally:
                self._writes.task_done()
        self._writes.task_done()

    def _raise_failed(self) -> None:
        """Raise the failed write's error as an OutputError, once."""
        if self._failed is not None:
            exc, self._failed = self._failed, None
            raise OutputError(f"cannot write the study's record: {type(exc).__name__}: "
                              f"{exc}") from None


def _identity(config: TuneConfig) -> dict:
    """The tune's identity as it reads back from JSON."""
    return json.loads(json.dumps(config.identity()))


def _check_identity(study, config: TuneConfig, path: Path) -> None:
    """Refuse a study whose identity is not ``config``'s, naming what differs."""
    known, wanted = study.user_attrs.get("identity"), _identity(config)
    if known is None or known == wanted:
        return
    diff = sorted(k for k in set(known) | set(wanted) if known.get(k) != wanted.get(k))
    raise ConfigurationError(
        f"the study in {path.parent} is a tune of another configuration ("
        + ", ".join(f"{k}: {known.get(k)!r} there, {wanted.get(k)!r} now" for k in diff)
        + "): choose another folder")


def check_record(path: Path, config: TuneConfig) -> None:
    """Refuse an existing study of another tune in ``path``, reading it only.

    Raises:
        ConfigurationError: It is another tune's.
        OutputError: It is not a database Optuna can open.
    """
    if not path.exists():
        return
    optuna = _optuna()
    try:
        storage = optuna.storages.RDBStorage(f"sqlite:///{path}", skip_table_creation=True)
        try:
            study = optuna.load_study(study_name=STUDY_NAME, storage=storage)
            _check_identity(study, config, path)
        finally:
            storage.engine.dispose()
    except KeyError:  # no study of that name: it will be made
        return
    except ConfigurationError:
        raise
    except Exception as exc:
        raise OutputError(f"cannot open the study {path}: {type(exc).__name__}: {exc}"
                          ) from None


def _fail_running(study) -> None:
    """Mark every RUNNING trial FAIL, to be evaluated again.

    The run that asked it was interrupted: the folder's lock says no other run uses it.
    """
    from optuna.trial import TrialState

    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        study.tell(trial.number, state=TrialState.FAIL)


def completed(study) -> dict[int, dict]:
    """Each told candidate: number → {"factors", "score", "costs", "feasible", "reason"}."""
    from optuna.trial import TrialState

    out = {}
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        attrs = trial.user_attrs
        out[int(attrs["candidate"])] = {
            "factors": dict(trial.params), "score": float(trial.value),
            "costs": attrs.get("costs", []), "feasible": bool(attrs.get("feasible")),
            "reason": attrs.get("reason", "")}
    return out


def add(study, number: int, distributions: dict, entry: dict) -> None:
    """Write candidate ``number``, complete, with its :func:`completed`-style entry."""
    from optuna.trial import create_trial

    study.add_trial(create_trial(
        params=entry["factors"], distributions=distributions, value=entry["score"],
        user_attrs={"candidate": number, "costs": entry["costs"],
                    "feasible": entry["feasible"], "reason": entry["reason"]}))


def copy_database(source: Path, target: Path) -> Path:
    """A consistent copy of the SQLite database ``source`` at ``target`` (SQLite's backup)."""
    try:
        src, dst = sqlite3.connect(source), sqlite3.connect(target)
        try:
            src.backup(dst)
        finally:
            dst.close()
            src.close()
    except sqlite3.Error as exc:
        raise OutputError(f"cannot copy the study {source} to {target}: {exc}") from None
    return target
