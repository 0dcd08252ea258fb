"""The data that ships with the package: ``configs/default.yaml`` and the ``problems/`` folder.

Both live at the top of the repository; the wheel maps them to ``pipeline.data.configs`` and
``pipeline.data.problems`` (pyproject.toml, ``package-dir``). Read them through
:mod:`pipeline.spec.resources`, which also finds them in a checkout or an editable install.
"""
