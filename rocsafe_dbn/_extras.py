"""Which optional part of the install (an extra) provides a missing library.

The core install is the modelling, inference, simulation and survey toolkit; the web app, Dask
clusters and MAVLink tooling are extras. A command that needs a missing one is refused in one
line naming the extra to install.
"""

from __future__ import annotations

# Top-level module -> the extra that installs it (see pyproject.toml).
EXTRA_OF = {
    "fastapi": "app",
    "starlette": "app",
    "uvicorn": "app",
    "dask": "cluster",
    "distributed": "cluster",
    "pymavlink": "mavlink",
}


def missing_extra_message(error: ImportError) -> str | None:
    """The one-line advice for an import of an extra's library that failed, or ``None`` when
    the missing module belongs to no extra (a broken install, a bug)."""
    name = (error.name or "").split(".")[0]
    extra = EXTRA_OF.get(name)
    if extra is None:
        return None
    return (f"this needs the optional {name!r} library of the {extra!r} extra; install it with "
            f"pip install 'rocsafe-dbn[{extra}]' (or pip install -e '.[{extra}]' in a checkout)")
