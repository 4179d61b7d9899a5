"""Optional dependencies: one helper that imports them or says exactly how to install them."""

from __future__ import annotations

import importlib
from types import ModuleType

from caltennis_data.errors import MissingDependencyError

__all__ = ["require_package"]


def require_package(module: str, extra: str, *, pip_name: str | None = None, purpose: str = "") -> ModuleType:
    """Import ``module`` or raise an error with the exact install command.

    Args:
        module: Importable module name, e.g. ``"onnxruntime"``.
        extra: The caltennis-data extra that provides it, e.g. ``"privacy"``.
        pip_name: Distribution name when it differs from the module name.
        purpose: What the package is needed for, shown in the message.

    Returns:
        The imported module.

    Raises:
        MissingDependencyError: When the module cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        why = f" for {purpose}" if purpose else ""
        raise MissingDependencyError(
            f"{pip_name or module!r} is needed{why} but is not installed ({exc}). "
            f"Install it with: pip install 'caltennis-data[{extra}]'"
        ) from exc
