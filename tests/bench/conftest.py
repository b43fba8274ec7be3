"""Fixtures of the bench tests: the live tests' small profile and tiny untrained checkpoint (one definition, in
tests/live/conftest.py), for ``bench e2e``, which runs the live page's per-frame work."""

from tests.live.conftest import small_cfg, tiny_model_path  # noqa: F401  (fixtures: pytest finds them here)
