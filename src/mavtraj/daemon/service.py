"""The daemon's main loop: config, logging, the engine, the control server, signals, systemd.

SIGTERM / SIGINT: the engine ends any flight with a hold / hand-over, the server closes, exit 0.
SIGHUP: the config file is re-read and re-validated; on an error the running config is kept
(logged). What a reload changes live: logging, the geofence, the arming policy. Link and
control-socket settings need a restart (a reload that changes them says so).
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from mavtraj.daemon.config import (
    DaemonConfig,
    LoggingConfig,
    apply_overrides,
    load_config,
    read_secret_file,
)
from mavtraj.daemon.engine_api import Engine, EnginePolicy
from mavtraj.daemon.sdnotify import Notifier
from mavtraj.daemon.server import ControlServer, ServerLimits
from mavtraj.errors import MavtrajError

__all__ = ["JsonFormatter", "Service", "setup_logging"]

log = logging.getLogger("mavtraj.daemon")

SHUTDOWN_TIMEOUT_S = 15.0
_LEVELS = {
    "debug": logging.DEBUG,
    "info": logging.INFO,
    "warning": logging.WARNING,
    "error": logging.ERROR,
}


class JsonFormatter(logging.Formatter):
    """One strict-JSON object per record: ts (UTC ISO 8601), level, logger, msg[, exc]."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": datetime.datetime.fromtimestamp(record.created, datetime.UTC).isoformat(
                timespec="milliseconds"
            ),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
            "thread": record.threadName,
        }
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out, allow_nan=False, default=str)


def setup_logging(cfg: LoggingConfig, stream: Any = None) -> None:
    """Replace the root handlers: text or JSON lines on stderr."""
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    handler = logging.StreamHandler(stream if stream is not None else sys.stderr)
    if cfg.format == "json":
        handler.setFormatter(JsonFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    root.setLevel(_LEVELS[cfg.level])


def _server_for(
    cfg: DaemonConfig, engine: Engine, extra_status: Callable[[], dict[str, Any]]
) -> ControlServer:
    ctl = cfg.control
    tcp = (ctl.tcp.bind, ctl.tcp.port) if ctl.tcp.enabled else None
    token = (
        read_secret_file(ctl.tcp.token_file, "control.tcp.token_file", cfg.source)
        if ctl.tcp.enabled and ctl.tcp.token_file is not None
        else None
    )
    return ControlServer(
        engine,
        ctl.socket,
        limits=ServerLimits(
            max_clients=ctl.max_clients,
            client_queue=ctl.client_queue,
            max_line_bytes=ctl.max_line_bytes,
            default_hold_s=cfg.flight.default_hold_s,
        ),
        fence=cfg.geofence,
        tcp=tcp,
        token=token,
        extra_status=extra_status,
    )


class Service:
    """Owns the engine and the server. :meth:`run` blocks until SIGTERM/SIGINT (or
    :meth:`request_stop`) and returns the exit code."""

    def __init__(
        self,
        config_path: Path,
        overrides: dict[str, Any],
        engine_factory: Callable[[DaemonConfig], Engine],
        notifier: Notifier | None = None,
        configure_logging: bool = True,
    ) -> None:
        self.config_path = config_path
        self.overrides = overrides
        self.cfg = apply_overrides(load_config(config_path), **overrides)
        self.engine_factory = engine_factory
        self.configure_logging = configure_logging  # False: leave the root logger alone (tests)
        self.notifier = notifier if notifier is not None else Notifier()
        self._stop = threading.Event()
        self._reload = threading.Event()
        self.engine: Engine | None = None
        self.server: ControlServer | None = None
        self.reloads = 0  # successful SIGHUP reloads
        self.reload_error: str | None = None  # the last failed reload's error (None: none)

    def _status(self) -> dict[str, Any]:
        return {
            "daemon": {
                "config": str(self.config_path),
                "reloads": self.reloads,
                "last_reload_error": self.reload_error,
                "allow_arm": self.cfg.flight.allow_arm,
            }
        }

    # signals (the handlers only set flags; the main loop acts)
    def _on_term(self, signum: int, frame: FrameType | None) -> None:
        self._stop.set()

    def _on_hup(self, signum: int, frame: FrameType | None) -> None:
        self._reload.set()  # the main loop looks at the flags at least every 0.5 s

    def request_stop(self) -> None:
        self._stop.set()

    def request_reload(self) -> None:
        self._reload.set()

    def install_signals(self) -> None:
        signal.signal(signal.SIGTERM, self._on_term)
        signal.signal(signal.SIGINT, self._on_term)
        signal.signal(signal.SIGHUP, self._on_hup)

    def run(self) -> int:
        if self.configure_logging:
            setup_logging(self.cfg.logging)
        engine = self.engine_factory(self.cfg)
        self.engine = engine
        server = _server_for(self.cfg, engine, self._status)
        server.start()  # refuses when a live daemon holds the socket: nothing started yet
        self.server = server
        try:
            engine.start()
            self.notifier.ready(f"serving {self.cfg.control.socket}")
            log.info(
                "mavtraj daemon ready: %s autopilot on %s, control socket %s",
                self.cfg.link.autopilot,
                self.cfg.link.connect,
                self.cfg.control.socket,
            )
            wd = self.notifier.watchdog_s
            period = min(0.5, wd / 2.0) if wd is not None else 0.5
            shown = ""
            while not self._stop.wait(period):
                # A deadlocked engine blocks status() here, and so stops the WATCHDOG=1 pings:
                # systemd then restarts the daemon. Dead server threads stop them too.
                state = engine.status().state.value
                if wd is not None:
                    if server.healthy():
                        self.notifier.watchdog()
                    else:
                        log.error("control server threads died: not petting the watchdog")
                if state != shown and self.notifier.enabled:
                    self.notifier.status(f"{state}; control socket {self.cfg.control.socket}")
                    shown = state
                if self._reload.is_set():
                    self._reload.clear()
                    self.reload()
        finally:
            log.info("stopping: holding / handing over any flight")
            self.notifier.stopping()
            try:
                engine.shutdown(SHUTDOWN_TIMEOUT_S)
            finally:
                server.stop()
                self.notifier.close()
        log.info("mavtraj daemon stopped")
        return 0

    def reload(self) -> bool:
        """Re-read the config; apply what can change live. False (old config kept) on error."""
        self.notifier.reloading()
        try:
            new = apply_overrides(load_config(self.config_path), **self.overrides)
        except MavtrajError as exc:
            self.reload_error = str(exc)
            log.error("reload: %s; keeping the running configuration", exc)
            self.notifier.ready("reload failed; running config kept")
            return False
        old = self.cfg
        for name in ("link", "control", "record_dir", "origin", "reconnect"):
            if getattr(new, name) != getattr(old, name):
                log.warning("reload: [%s] changed; restart the daemon to apply it", name)
        flight_changed = dataclasses.replace(new.flight, allow_arm=old.flight.allow_arm)
        if flight_changed != old.flight:
            log.warning("reload: [flight] settings other than allow_arm need a restart")
        applied = dataclasses.replace(
            old,
            logging=new.logging,
            geofence=new.geofence,
            flight=dataclasses.replace(old.flight, allow_arm=new.flight.allow_arm),
        )
        self.cfg = applied
        self.reloads += 1
        self.reload_error = None
        if self.configure_logging:
            setup_logging(applied.logging)
        if self.engine is not None:
            self.engine.set_policy(
                EnginePolicy(allow_arm=applied.flight.allow_arm, fence=applied.geofence)
            )
        if self.server is not None:
            self.server.fence = applied.geofence
        log.info(
            "reload: config re-read (allow_arm=%s, geofence=%s)",
            applied.flight.allow_arm,
            applied.geofence.as_dict() if applied.geofence else None,
        )
        self.notifier.ready("config reloaded")
        return True
