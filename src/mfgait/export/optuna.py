"""Export an mfgait study to Optuna storage: one Optuna study per source.

``export_optuna(study, "sqlite:///out.db")`` writes, through Optuna's public API only
(:func:`optuna.create_study`, :func:`optuna.trial.create_trial`, :meth:`optuna.Study.add_trial`), one
Optuna study named ``<prefix>-<source>`` (``prefix`` defaults to the mfgait study's name) for each of the
study's sources, so that optuna-dashboard (``optuna-dashboard sqlite:///out.db``) and
:mod:`optuna.visualization` open it like any other Optuna study:

- direction ``minimize`` (the cost);
- every parameter with ``FloatDistribution(low, high)`` from the study's bounds;
- the state mapped to :class:`optuna.trial.TrialState` and the value of every complete trial, except the
  trials Optuna must never call best, which become ``FAIL`` with the user attribute ``mfgait_fail_as``
  saying why (``"fell"``, ``"excluded"``, ``"abandoned"``) and, when the trial had one, its stored value as
  ``mfgait_value``:

  - a complete trial in which the robot fell (a real trial with ``fell``; a simulated one whose runs all
    fell): its stored value is J_max (5.11), the clipped stand-in for a cost that was not measured, and it
    can be the lowest value (below an unclipped cost with ``falls = "constraint"``, tied with the clipped
    ones otherwise), so exported as ``COMPLETE`` it would be Optuna's ``best_trial``. ``FAIL`` keeps it out
    of ``best_trial`` and of the samplers' history in every Optuna version the extra allows (>= 4.0);
    the ``constraints`` argument of ``create_trial`` (infeasible trials are never best) would keep the value
    in the plots, but the installed Optuna 5.1 has it and older signatures do not.
    A simulated trial in which only some runs fell stays ``COMPLETE`` (its value is a cost of runs);
  - an ``excluded`` trial (``mfgait trials --exclude``: taken out of the model, its reason in ``reason``);
  - an ``abandoned`` trial (given up before it ran).

  ``mfgait_state`` always holds the mfgait state;
- the trial's start and end times (mfgait stores UTC; Optuna uses naive local time);
- user attributes: ``source``, ``mfgait_number`` (the trial number in the mfgait study, which counts
  both sources), ``mfgait_state``, ``origin``, ``reason`` (why a trial failed or was excluded), ``fell``,
  ``falls`` (falls among the simulated runs of an averaged trial), ``kld_raw``/``kld_filtered`` of the
  proposal, and every other stored user attribute that is a number, a string, a bool or a list of those
  (nested records such as the per-run summaries ``runs`` stay in the mfgait study);
- study user attributes: the mfgait study's path, method, seed, source costs, bounds and stop reason, and
  ``mfgait_export = "complete"`` once every trial is written.

The export is all or nothing. Every trial is built and checked before anything is written; if writing
fails anyway (or is interrupted), the Optuna studies this export created are deleted again, so a retry
starts clean. A target name that is already taken is an :class:`ExportError` (nothing written) unless
``replace`` is set, which deletes the studies of those names first (only once every trial has been
built). A bad storage URL, or a URL that points at the mfgait study's own file, is an :class:`ExportError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from mfgait.errors import MfgaitError
from mfgait.study import Study, Trial, TrialState
from mfgait.study.history import has_cost


class ExportError(MfgaitError):
    """The export cannot be written (no optuna, bad storage URL, a study name already taken)."""


@dataclass(frozen=True)
class ExportedStudy:
    """What :func:`export_optuna` wrote for one source."""

    source: str
    study_name: str
    n_trials: int
    n_complete: int


_SCALARS = (str, int, float, bool)


def _import_optuna() -> Any:
    try:
        import optuna
    except ImportError as exc:
        raise ExportError("the Optuna export needs the optuna package: pip install 'mfgait[optuna]'") from exc
    return optuna


def _state_map(optuna: Any) -> dict[str, Any]:
    ts = optuna.trial.TrialState
    return {TrialState.WAITING: ts.WAITING, TrialState.RUNNING: ts.RUNNING, TrialState.COMPLETE: ts.COMPLETE,
            TrialState.FAIL: ts.FAIL, TrialState.ABANDONED: ts.FAIL, TrialState.EXCLUDED: ts.FAIL}


def fail_as(trial: Trial) -> str | None:
    """Why a trial is exported as ``FAIL`` though mfgait does not call it failed (see the module docstring):
    ``"fell"``, ``"excluded"``, ``"abandoned"``, or None."""
    if trial.state == TrialState.COMPLETE:
        if trial.source == "real" and trial.fell:
            return "fell"
        return None if has_cost(trial) else "fell"  # every run fell: the value is J_max, not a cost
    if trial.state in (TrialState.EXCLUDED, TrialState.ABANDONED):
        return trial.state
    return None


def _plain(value: Any) -> bool:
    if value is None or isinstance(value, _SCALARS):
        return not (isinstance(value, float) and not math.isfinite(value))
    if isinstance(value, list):
        return all(v is None or (isinstance(v, _SCALARS) and _plain(v)) for v in value)
    return False


def trial_user_attrs(trial: Trial) -> dict[str, Any]:
    """The user attributes an exported trial carries (see the module docstring)."""
    attrs: dict[str, Any] = {k: v for k, v in trial.user_attrs.items() if _plain(v)}
    attrs.update({"source": trial.source, "mfgait_number": trial.number, "mfgait_state": trial.state,
                  "origin": trial.origin})
    if trial.reason:
        attrs["reason"] = trial.reason
    why = fail_as(trial)
    if why is not None:
        attrs["mfgait_fail_as"] = why
        if trial.value is not None and math.isfinite(trial.value):
            attrs["mfgait_value"] = float(trial.value)
    for key in ("kld_raw", "kld_filtered"):
        v = trial.info.get(key)
        if v is not None and _plain(v):
            attrs[key] = v
    return attrs


def _local_naive(stamp: str | None) -> datetime | None:
    if not stamp:
        return None
    dt = datetime.fromisoformat(stamp)
    return dt.astimezone().replace(tzinfo=None) if dt.tzinfo is not None else dt


def _open_storage(optuna: Any, url: str, study: Study) -> Any:
    if not isinstance(url, str) or "://" not in url:
        raise ExportError(f"--optuna {url!r} is not a storage URL; use e.g. sqlite:///out.db")
    if url.startswith("sqlite:///"):
        target = Path(url[len("sqlite:///"):].split("?", 1)[0])
        if target.exists() and target.resolve() == study.path.resolve():
            raise ExportError(f"--optuna {url!r} points at the mfgait study {study.path} itself; "
                              "export to another file")
        if not target.parent.is_dir():
            raise ExportError(f"--optuna {url!r}: the folder {target.parent} does not exist")
    try:
        return optuna.storages.RDBStorage(url)
    except ImportError as exc:
        raise ExportError(f"--optuna {url!r}: the database driver for this URL is not installed ({exc})") from exc
    except Exception as exc:  # SQLAlchemy's ArgumentError, OperationalError, ...: not a usable URL
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ExportError(f"--optuna {url!r}: cannot open this storage ({first})") from exc


def _frozen_trials(optuna: Any, study: Study, source: str) -> list[Any]:
    """The source's trials as Optuna ``FrozenTrial`` objects (built and checked by Optuna, nothing written)."""
    distributions = {n: optuna.distributions.FloatDistribution(lo, hi) for n, (lo, hi) in
                     zip(study.param_names, study.bounds.tolist(), strict=True)}
    states = _state_map(optuna)
    out = []
    for t in study.trials:
        if t.source != source:
            continue
        failed_as = fail_as(t)
        complete = t.state == TrialState.COMPLETE and failed_as is None
        try:
            ft = optuna.trial.create_trial(
                state=states[t.state] if failed_as is None else optuna.trial.TrialState.FAIL,
                value=t.value if complete else None,
                params=dict(t.params),
                distributions=distributions,
                user_attrs=trial_user_attrs(t),
            )
        except (ValueError, TypeError) as exc:
            raise ExportError(f"{study.path}: trial {t.number} cannot be exported to Optuna ({exc}); "
                              "nothing was written") from exc
        if t.state != TrialState.WAITING:
            ft.datetime_start = _local_naive(t.datetime_start or t.datetime_created)
        if t.state not in TrialState.OPEN:
            ft.datetime_complete = _local_naive(t.datetime_complete) or ft.datetime_start
        out.append(ft)
    return out


def _taken(optuna: Any, storage: Any, url: str, names: list[str]) -> str:
    """The error message for target names that already exist (and whether such a study is a leftover)."""
    name = names[0]
    note = ""
    try:
        if optuna.load_study(study_name=name, storage=storage).user_attrs.get("mfgait_export") == "incomplete":
            note = " (an export that was killed before it finished)"
    except Exception:  # noqa: BLE001 - only for the message
        pass
    return (f"--optuna {url!r} already has a study named {name!r}{note}; choose another --name or another "
            "storage, or --replace to overwrite it (nothing was written)")


def export_optuna(study: Study, url: str, prefix: str | None = None, replace: bool = False) -> list[ExportedStudy]:
    """Write one Optuna study per source of ``study`` to the Optuna storage ``url``, all or nothing; see the
    module docstring. ``replace``: delete existing Optuna studies of the target names first."""
    optuna = _import_optuna()
    storage = _open_storage(optuna, url, study)
    prefix = study.name if prefix is None else prefix
    if not isinstance(prefix, str) or not prefix:
        raise ExportError(f"the Optuna study name prefix must be a non-empty string, got {prefix!r}")
    names = {src: f"{prefix}-{src}" for src in study.sources}
    taken = set(optuna.get_all_study_names(storage))
    clash = [n for n in names.values() if n in taken]
    if clash and not replace:
        raise ExportError(_taken(optuna, storage, url, clash))
    frozen = {src: _frozen_trials(optuna, study, src) for src in names}
    for name in clash:
        optuna.delete_study(study_name=name, storage=storage)
    created: list[str] = []
    out: list[ExportedStudy] = []
    try:
        for src, name in names.items():
            ostudy = optuna.create_study(storage=storage, study_name=name, direction="minimize")
            created.append(name)
            ostudy.set_user_attr("mfgait_export", "incomplete")
            ostudy.set_user_attr("mfgait_study", str(study.path))
            ostudy.set_user_attr("source", src)
            ostudy.set_user_attr("method", study.method)
            ostudy.set_user_attr("seed", study.seed)
            ostudy.set_user_attr("source_costs", dict(study.sources))
            ostudy.set_user_attr("bounds", {n: [lo, hi] for n, (lo, hi) in
                                            zip(study.param_names, study.bounds.tolist(), strict=True)})
            ostudy.set_user_attr("stop_reason", study.stop_reason)
            for ft in frozen[src]:
                ostudy.add_trial(ft)
            out.append(ExportedStudy(src, name, len(frozen[src]),
                                     sum(1 for ft in frozen[src] if ft.state == optuna.trial.TrialState.COMPLETE)))
        for name in created:
            optuna.load_study(study_name=name, storage=storage).set_user_attr("mfgait_export", "complete")
    except BaseException as exc:
        left = _remove(optuna, storage, created)
        if isinstance(exc, Exception):
            tail = (f"; could not remove {left} from it, delete them with optuna.delete_study" if left
                    else "; nothing was left in it")
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ExportError(f"--optuna {url!r}: the export failed ({first}){tail}") from exc
        raise
    return out


def _remove(optuna: Any, storage: Any, names: list[str]) -> list[str]:
    """Delete the Optuna studies ``names`` (a failed export's); the names that could not be deleted."""
    left = []
    for name in names:
        try:
            optuna.delete_study(study_name=name, storage=storage)
        except Exception:  # noqa: BLE001 - reported by name to the caller
            left.append(name)
    return left
