"""The ``caltennis`` command line: a thin layer over the library (see :mod:`.main`)."""
