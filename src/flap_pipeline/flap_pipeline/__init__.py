"""flap_pipeline: the ``flap`` command and the report of a whole pipeline run.

Why a package of its own: docs/design.md, "Where the pieces live".
"""
