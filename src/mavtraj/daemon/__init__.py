"""The companion daemon: a control socket in front of one flight engine.

``engine_api`` (the interface the service drives), ``config`` (TOML), ``geofence`` (pure),
``protocol`` (JSON lines), ``server`` (the control socket), ``client``, ``sdnotify``,
``service`` (the main loop) and ``engine_adapter`` (temporary: the engine over ``mavtraj.fly``).
See docs/daemon.md.
"""
