"""Loaded by every Python process of a test (PYTHONPATH, tests/conftest.py): the node guard."""

import scara_node_guard

scara_node_guard.install()
