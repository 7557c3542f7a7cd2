"""The browser monitor: a tree's tick log drawn as a web page, replayed (``bt-assembly view``)
or live while an episode runs (``bt-assembly run --monitor``, server-sent events on
localhost).

* :mod:`~bt_assembly.monitor.model`: tick-log records to the page's compact data.
* :mod:`~bt_assembly.monitor.page`: the self-contained HTML page (its JS and CSS ship in
  ``bt_assembly/data/monitor/``; no network access).
* :mod:`~bt_assembly.monitor.server`: the local HTTP server, for a log (``view``) and live.
"""
