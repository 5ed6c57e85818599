"""The mission designer: a local web app over the survey planner and the search simulator.

``rocsafe-dbn serve`` starts it; :func:`create_app` builds the ASGI application (for
tests, or to serve it another way).
"""

from rocsafe_dbn.app.server import AppSettings, create_app

__all__ = ["AppSettings", "create_app"]
