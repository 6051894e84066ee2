"""Experiments: seeded, resumable task runs (runner) and the paper's figures and studies."""

from __future__ import annotations
