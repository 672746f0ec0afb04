"""The post-processing interface: applications that turn the streamed rows into metrics.

An application is registered by name (``register``); a scenario names it with
``application = "<name>"`` and gives its settings in ``[metrics]``, a table the engine does
not read. For a run the engine asks the application for an :class:`Observer`, which

1. checks its settings and the recorded columns before anything is written (``start``);
2. receives every recorded row while the run streams (``observe``, looked up once after
   ``start``: keep it cheap, it runs once per communication point; or ``observe_block`` with
   many rows at once when the master steps in C);
3. returns a dict of metrics at the end (``result``), also for an incomplete run;
4. may write artefacts such as plots once the results file is safely written (``after``).

Without an application a run records results.csv and metrics.json with the run's own facts
(steps, wall time, ...) only.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional

from .errors import ConfigurationError


class Observer:
    """Base class: does nothing. Override what the application needs."""
    # keys of its result that metrics.json shows first, in this order (the rest sorted)
    lead: tuple[str, ...] = ()

    def start(self, columns: list[str]) -> None:
        """Called with the recorded column names ('time' first) before anything is written;
        raise ConfigurationError if the application cannot work on them."""

    def observe(self, row: list[float]) -> None:
        """One recorded row [t, values...] (do not keep the list: copy what you need)."""

    def observe_block(self, data: bytes, columns: int) -> None:
        """Rows in a block, as the bytes of rows x ``columns`` doubles (the C stepping loop,
        cloop.py); by default each row goes to ``observe``. Override to take blocks whole."""
        from .recording import block_rows
        observe = self.observe
        for row in block_rows(data, columns):
            observe(row)

    def result(self, complete: bool) -> dict:
        """The metrics (JSON-serialisable), merged into metrics.json."""
        return {}

    def after(self, results: Path, out_dir: Path) -> dict:
        """Artefacts written after the results are safe (e.g. {"plots": [...]})."""
        return {}


class Application:
    """A named post-processing. ``check`` validates settings; ``observer`` makes one per run."""
    name = ""
    # metrics a sweep tabulates per run (flattened keys, e.g. 'rmse.x'), and those it summarises
    sweep_columns: tuple[str, ...] = ()
    summary_columns: tuple[str, ...] = ()

    def check(self, settings: dict, where: str) -> None:
        """Raise ConfigurationError naming ``where`` if the settings are not valid."""
        if settings:
            raise ConfigurationError(f"{where}: [metrics]: application {self.name!r} takes no settings")

    def observer(self, settings: dict, scenario, plots: bool) -> Observer:
        return Observer()

    def summary(self, info: dict) -> list[str]:
        """Lines for the command line after a run."""
        return []

    def sweep_figure(self, by_variant: dict[str, list[dict]], variants: list[str],
                     out_dir: Path, figure_format: str = "png") -> Optional[Path]:
        """A figure of a sweep's distribution per variant (rows of sweep.csv) as a
        ``figure_format`` file, or None."""
        return None


_REGISTRY: dict[str, Callable[[], Application]] = {}
_LOADED: dict[str, Application] = {}


def register(name: str, factory: Callable[[], Application]) -> None:
    """Make ``application = name`` available to scenarios; the factory is called on first use."""
    _REGISTRY[name] = factory
    _LOADED.pop(name, None)


def registered() -> list[str]:
    return sorted(_REGISTRY)


def application(name: Optional[str], where: str = "scenario") -> Optional[Application]:
    if name is None:
        return None
    if name not in _REGISTRY:
        raise ConfigurationError(f"{where}: application {name!r} is not registered "
                                 f"(registered: {', '.join(registered()) or 'none'})")
    if name not in _LOADED:
        _LOADED[name] = _REGISTRY[name]()
    return _LOADED[name]


def check_settings(name: Optional[str], settings: dict[str, Any], where: str) -> None:
    if name is None:
        if settings:
            raise ConfigurationError(f"{where}: [metrics] is given but no 'application' names "
                                     f"who reads it (registered: {', '.join(registered()) or 'none'})")
        return
    application(name, where).check(settings, where)


def make_observer(scenario, plots: bool) -> Observer:
    app = application(scenario.application, str(scenario.path))
    return Observer() if app is None else app.observer(scenario.metrics, scenario, plots)
