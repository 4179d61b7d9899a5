"""The public API: every exported name resolves, and importing the package stays light."""

import subprocess
import sys

import caltennis_data


def test_every_exported_name_resolves():
    missing = [name for name in caltennis_data.__all__ if not hasattr(caltennis_data, name)]
    assert missing == []
    assert len(set(caltennis_data.__all__)) == len(caltennis_data.__all__)


def test_export_table_points_at_the_defining_modules():
    # A name's table entry must be where it is really defined (or re-exported), not a stale row.
    import importlib

    for module, names in caltennis_data._EXPORTS.items():
        mod = importlib.import_module(module)
        for name in names:
            assert getattr(caltennis_data, name) is getattr(mod, name), (module, name)


def test_every_exception_type_is_exported_eagerly():
    # errors.py's __all__ is the one list; the package exports exactly those (imported eagerly, not
    # through __getattr__), and every CaltennisError subclass of errors.py is in it.
    import inspect

    from caltennis_data import errors

    defined = {n for n, v in vars(errors).items() if inspect.isclass(v) and issubclass(v, errors.CaltennisError)}
    assert set(errors.__all__) == defined
    for name in errors.__all__:
        assert name in caltennis_data.__all__ and vars(caltennis_data)[name] is getattr(errors, name), name


def test_unknown_name_raises_attribute_error():
    try:
        caltennis_data.no_such_function  # noqa: B018
    except AttributeError as exc:
        assert "no_such_function" in str(exc)
    else:
        raise AssertionError("expected AttributeError")


def test_import_does_not_load_heavy_libraries():
    # `import caltennis_data` (and so `caltennis --help`) must not pay for scipy, torch, PyAV or
    # onnxruntime; they load when a command or attribute needs them.
    code = (
        "import sys, caltennis_data, caltennis_data.cli.main as m; m.build_parser(); "
        "heavy = [n for n in ('scipy', 'torch', 'av', 'onnxruntime', 'datasets', 'pyarrow', 'cv2') "
        "if n in sys.modules]; print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"heavy modules imported eagerly: {out}"
