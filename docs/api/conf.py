"""Sphinx configuration of the API reference (``make docs``: warnings are errors)."""

project = "etswarm"
author = "the etswarm developers"
extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
autodoc_typehints = "signature"
autodoc_member_order = "bysource"
autodoc_class_signature = "separated"
html_theme = "alabaster"
html_static_path: list[str] = []
exclude_patterns = ["_build"]
