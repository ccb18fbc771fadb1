"""Live view of a run: the panto topics over the Foxglove WebSocket protocol and as a web page.

* :mod:`~panto_ros.view.server` -- ``panto view``: the node (either backend), the WebSocket/HTTP
  server, the tick.
* :mod:`~panto_ros.view.foxglove` -- the frames of ``foxglove.websocket.v1`` (read-only subset).
* :mod:`~panto_ros.view.page` -- what the page plots, from decoded messages.
* ``static/`` -- the page (``index.html``, ``view.js``, ``view.css``) and uPlot 1.6.32 (MIT,
  ``uPlot.LICENSE``), vendored from the npm registry (``npm pack uplot@1.6.32``, files of
  ``dist/`` copied unchanged; tarball sha256 4b8a8191e425658e3ea8c8c1314b0fc679c861ee3a1af2b20c7b16ba50b5133d).

Needs the ``view`` extra (``websockets``, ``rosbags``).
"""
