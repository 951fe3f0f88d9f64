"""A Jupyter server extension that turns Nagle's algorithm off on the kernels' websockets.

Tornado leaves ``TCP_NODELAY`` off on a websocket unless its handler calls
``set_nodelay(True)``, and jupyter_server does not. A kernel answers a message with several
websocket frames in a row (``status: busy``, the answer, ``status: idle``): with Nagle on,
a frame sent while an earlier one is unacknowledged is held until the acknowledgement, which
the browser delays (40 ms on Linux) unless it has something to send. An anywidget round trip
paid ~40 ms of its ~56 ms for that (docs/benchmarks/app.md).

Loaded by ``explorer lab`` (``--ServerApp.jpserver_extensions``) and ``explorer app``
(Voilà loads no server extension: ``--Voila.kernel_websocket_connection_class``, see
:mod:`explorer.app.launch`). An install from a wheel also enables it for every ``jupyter lab``
/ ``jupyter server`` of the environment (``etc/jupyter/jupyter_server_config.d/explorer.json``,
pyproject's data-files); an editable install carries no data files: copy
``jupyter-config/jupyter_server_config.d/explorer.json`` there, or start ``jupyter lab
--ServerApp.jpserver_extensions=explorer.app.nodelay=True``. It wraps the server's kernel
websocket connection class (whatever is configured), so it composes with others.
"""

from __future__ import annotations

import inspect

from jupyter_server.services.kernels.connection.channels import ZMQChannelsWebsocketConnection

EXTENSION = "explorer.app.nodelay"


def nodelay_connection(cls: type) -> type:
    """A subclass of the kernel websocket connection class ``cls`` whose ``connect`` first
    sets ``TCP_NODELAY`` on its websocket (``cls`` itself when it does so already)."""
    if getattr(cls, "explorer_nodelay", False):
        return cls

    class NoDelay(cls):
        explorer_nodelay = True

        async def connect(self):
            self.websocket_handler.set_nodelay(True)
            connected = super().connect()
            return (await connected) if inspect.isawaitable(connected) else connected

    NoDelay.__name__ = NoDelay.__qualname__ = f"NoDelay{cls.__name__}"
    NoDelay.__module__ = __name__
    return NoDelay


#: jupyter_server's own connection class with ``TCP_NODELAY`` (Voilà's
#: ``Voila.kernel_websocket_connection_class``, which loads no server extension).
NoDelayZMQChannelsWebsocketConnection = nodelay_connection(ZMQChannelsWebsocketConnection)
VOILA_CONNECTION = f"{__name__}.{NoDelayZMQChannelsWebsocketConnection.__name__}"


def _jupyter_server_extension_points() -> list[dict]:
    return [{"module": EXTENSION}]


def _load_jupyter_server_extension(serverapp) -> None:
    settings = serverapp.web_app.settings
    settings["kernel_websocket_connection_class"] = nodelay_connection(settings["kernel_websocket_connection_class"])
    serverapp.log.info(f"{EXTENSION}: TCP_NODELAY on the kernels' websockets")
